"""An episode as a video: the overview camera, every k-th frame, with a safety overlay.

Each kept frame is rendered with the TinyRenderer (:func:`~hri_env.sim.render.render_rgb`,
PyBullet DIRECT) and drawn over with Pillow: the closest *observed* keypoint pair (a line
between the tracked human keypoint and the robot keypoint, projected with the camera, and
its name and distance as text), the time, the regime, contacts, and a red border with
``VIOLATION`` while the judge finds one. :meth:`EpisodeVideo.save` writes a GIF (Pillow)
or an MP4 (ffmpeg) through imageio, atomically.

The cost stays bounded: at most ``max_frames`` frames are kept. When one more would be
kept, every other kept frame is dropped and the stride doubles, so the video still spans
the whole episode; each doubling renders ``max_frames / 2`` more, so the rendering grows
with the logarithm of the episode's length (725 renders for the 6585 frames of a
20-cycle scenario-5 run at stride 3).

Needs the ``video`` extra (``imageio``, ``imageio-ffmpeg`` for MP4, ``pillow``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from numpy.typing import NDArray

from hri_env.keypoints import HUMAN_KEYPOINTS, ROBOT_KEYPOINTS

if TYPE_CHECKING:
    from hri_env.cell import CellSpec
    from hri_env.geometry import CapsuleSet
    from hri_env.sim.cell_sim import FrameResult

# PyBullet (render, world), Pillow and imageio are imported where they are used, so the
# command line can read this module's defaults without loading them.

VIDEO_FORMATS: Final[tuple[str, ...]] = (".gif", ".mp4")
"""File suffixes :meth:`EpisodeVideo.save` writes."""

DEFAULT_SIZE: Final = (320, 240)
"""(width, height) of a video frame in pixels."""

DEFAULT_STRIDE: Final = 3
"""Keep every 3rd perception frame: 10 frames per simulated second at 30 Hz."""

DEFAULT_MAX_FRAMES: Final = 300
"""Frames a video keeps at most."""

MAX_SIDE_PX: Final = 1280
"""Largest width or height of a video frame."""

VIOLATION_RGB: Final = (230, 0, 0)
"""Border and text colour while the judge finds a violation."""

PAIR_RGB: Final = (255, 215, 0)
"""Colour of the closest observed pair's line."""

REGIME_RGB: Final = {"stop": (214, 39, 40), "reduced": (255, 127, 14), "full": (44, 160, 44)}
"""Regime label colours (as in the benchmark's timelines)."""

BORDER_PX: Final = 4


def missing_video_support(path: str | Path) -> str | None:
    """Why ``path`` cannot be written here (bad suffix, a package missing), else None."""
    suffix = Path(path).suffix.lower()
    if suffix not in VIDEO_FORMATS:
        return f"a video file must end in {' or '.join(VIDEO_FORMATS)}, got '{path}'"
    modules = ["imageio", "PIL"] + (["imageio_ffmpeg"] if suffix == ".mp4" else [])
    for module in modules:
        try:
            __import__(module)
        except ImportError:
            return f"writing '{path}' needs the package '{module}': pip install 'hri_env[video]'"
    return None


@dataclass(frozen=True)
class FrameOverlay:
    """What the overlay of one frame shows.

    Attributes:
        t_s: Simulated time.
        regime: ``stop``, ``reduced`` or ``full``.
        violation: Whether the judge found a violation in the frame.
        contacts: Contact samples in the frame (admissible or not).
        unsafe_contacts: Unsafe contact samples in the frame.
        pair: (human, robot) keypoint names of the closest observed pair, None if nobody
            is tracked.
        pair_points_m: Their positions (2, 3) in the world frame, None with ``pair``.
        distance_m: Their distance (centre to centre), NaN with no pair.
    """

    t_s: float
    regime: str
    violation: bool = False
    contacts: int = 0
    unsafe_contacts: int = 0
    pair: tuple[str, str] | None = None
    pair_points_m: NDArray[np.float64] | None = None
    distance_m: float = math.nan

    @classmethod
    def of(
        cls,
        frame: FrameResult,
        regime: str,
        *,
        violation: bool = False,
        contacts: int = 0,
        unsafe_contacts: int = 0,
    ) -> FrameOverlay:
        """The overlay of ``frame``, its closest observed pair found from its keypoints."""
        human = np.asarray(frame.human_keypoints_m, dtype=np.float64)
        robot = np.asarray(frame.robot_keypoints_m, dtype=np.float64)
        distances = np.linalg.norm(human[:, None, :] - robot[None, :, :], axis=2)
        distances[np.isnan(distances)] = np.inf
        h, r = divmod(int(np.argmin(distances)), distances.shape[1])
        seen = math.isfinite(distances[h, r])
        return cls(
            t_s=float(frame.t_s),
            regime=regime,
            violation=bool(violation),
            contacts=int(contacts),
            unsafe_contacts=int(unsafe_contacts),
            pair=(HUMAN_KEYPOINTS[h], ROBOT_KEYPOINTS[r]) if seen else None,
            pair_points_m=np.stack([human[h], robot[r]]) if seen else None,
            distance_m=float(distances[h, r]) if seen else math.nan,
        )


def overview_projection(width: int, height: int) -> NDArray[np.float64]:
    """(4, 4) matrix from world coordinates to clip space of the overview camera.

    The same view and projection :func:`~hri_env.sim.render.render_rgb` renders with
    (OpenGL convention; the matrices are computed as PyBullet does).
    """
    from hri_env.sim.render import (
        FAR_M,
        NEAR_M,
        OVERVIEW_EYE_M,
        OVERVIEW_TARGET_M,
        OVERVIEW_VERTICAL_FOV_DEG,
    )

    eye, target = np.asarray(OVERVIEW_EYE_M), np.asarray(OVERVIEW_TARGET_M)
    forward = (target - eye) / np.linalg.norm(target - eye)
    side = np.cross(forward, (0.0, 0.0, 1.0))
    side /= np.linalg.norm(side)
    up = np.cross(side, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = side, up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    f = 1.0 / math.tan(math.radians(OVERVIEW_VERTICAL_FOV_DEG) / 2.0)
    projection = np.zeros((4, 4))
    projection[0, 0] = f / (width / height)
    projection[1, 1] = f
    projection[2, 2] = (FAR_M + NEAR_M) / (NEAR_M - FAR_M)
    projection[2, 3] = 2.0 * FAR_M * NEAR_M / (NEAR_M - FAR_M)
    projection[3, 2] = -1.0
    return projection @ view


def project_px(points_m: NDArray[np.float64], width: int, height: int) -> NDArray[np.float64]:
    """(N, 2) pixel coordinates (x right, y down) of world points in the overview image.

    Points behind the camera come out NaN.
    """
    points = np.atleast_2d(np.asarray(points_m, dtype=np.float64))
    clip = np.c_[points, np.ones(len(points))] @ overview_projection(width, height).T
    w = clip[:, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = clip[:, :2] / w[:, None]
    ndc[w <= 0.0] = np.nan
    return np.c_[(ndc[:, 0] + 1.0) * 0.5 * width, (1.0 - ndc[:, 1]) * 0.5 * height]


def draw_overlay(image: NDArray[np.uint8], overlay: FrameOverlay) -> NDArray[np.uint8]:
    """A copy of ``image`` (H, W, 3) with ``overlay`` drawn on it."""
    from PIL import Image, ImageDraw, ImageFont  # the video extra

    height, width = image.shape[:2]
    picture = Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8))
    draw = ImageDraw.Draw(picture)
    font_px = max(9, height // 20)
    font = ImageFont.load_default(size=font_px)  # FreeTypeFont: its size is font_px
    line_px = max(2, height // 120)
    if overlay.pair_points_m is not None:
        (x0, y0), (x1, y1) = project_px(overlay.pair_points_m, width, height)
        if np.isfinite([x0, y0, x1, y1]).all():
            draw.line([(x0, y0), (x1, y1)], fill=PAIR_RGB, width=line_px)
            for x, y in ((x0, y0), (x1, y1)):
                r = line_px + 1
                draw.ellipse([x - r, y - r, x + r, y + r], fill=PAIR_RGB, outline=(0, 0, 0))
    step = font_px + 2
    x, y = BORDER_PX + 3, BORDER_PX + 2
    regime_rgb = REGIME_RGB.get(overlay.regime, (255, 255, 255))
    draw.text(
        (x, y),
        f"t {overlay.t_s:6.2f} s  {overlay.regime}",
        fill=regime_rgb,
        font=font,
        stroke_width=1,
        stroke_fill=(0, 0, 0),
    )
    pair = (
        f"{overlay.pair[0]}-{overlay.pair[1]} {overlay.distance_m:.2f} m"
        if overlay.pair is not None
        else "nobody tracked"
    )
    draw.text((x, y + step), pair, fill=PAIR_RGB, font=font, stroke_width=1, stroke_fill=(0, 0, 0))
    if overlay.unsafe_contacts:
        draw.text(
            (x, height - BORDER_PX - step - 2),
            "UNSAFE CONTACT",
            fill=VIOLATION_RGB,
            font=font,
            stroke_width=1,
            stroke_fill=(255, 255, 255),
        )
    elif overlay.contacts:
        draw.text(
            (x, height - BORDER_PX - step - 2),
            "contact (admissible)",
            fill=(255, 255, 255),
            font=font,
            stroke_width=1,
            stroke_fill=(0, 0, 0),
        )
    if overlay.violation:
        draw.rectangle([0, 0, width - 1, height - 1], outline=VIOLATION_RGB, width=BORDER_PX)
        label = "VIOLATION"
        text_w = draw.textlength(label, font=font)
        draw.text(
            (width - BORDER_PX - 3 - text_w, y),
            label,
            fill=VIOLATION_RGB,
            font=font,
            stroke_width=1,
            stroke_fill=(255, 255, 255),
        )
    return np.asarray(picture, dtype=np.uint8)


class EpisodeVideo:
    """Collects the frames of one episode from the overview camera and writes them.

    Args:
        cell: The cell (its own PyBullet DIRECT world is built for rendering).
        size: (width, height) in pixels, each in [16, :data:`MAX_SIDE_PX`] and even
            (MP4's colour format needs it).
        stride: Keep every ``stride``-th frame given to :meth:`add` (>= 1).
        max_frames: Frames kept at most (>= 2); see the module docstring.
        frame_rate_hz: Perception frames per simulated second (for real-time playback).
        shadow: Render shadows (about 3x the rendering time).

    Raises:
        ValueError: For a size, stride, max_frames or frame rate out of range.
    """

    def __init__(
        self,
        cell: CellSpec,
        *,
        size: tuple[int, int] = DEFAULT_SIZE,
        stride: int = DEFAULT_STRIDE,
        max_frames: int = DEFAULT_MAX_FRAMES,
        frame_rate_hz: float = 30.0,
        shadow: bool = False,
    ) -> None:
        width, height = size
        for name, value in (("width", width), ("height", height)):
            if not isinstance(value, int) or not 16 <= value <= MAX_SIDE_PX or value % 2:
                raise ValueError(
                    f"video {name} must be an even integer in [16, {MAX_SIDE_PX}], got {value!r}"
                )
        for name, value, low in (("stride", stride, 1), ("max_frames", max_frames, 2)):
            if not isinstance(value, int) or isinstance(value, bool) or value < low:
                raise ValueError(f"video {name} must be an integer >= {low}, got {value!r}")
        if not (math.isfinite(frame_rate_hz) and frame_rate_hz > 0.0):
            raise ValueError(f"frame_rate_hz must be > 0, got {frame_rate_hz!r}")
        self.size = (width, height)
        self.stride = stride
        self.max_frames = max_frames
        self.frame_rate_hz = float(frame_rate_hz)
        self.shadow = shadow
        self.frames: list[NDArray[np.uint8]] = []
        self.times_s: list[float] = []
        """Simulated time of each kept frame."""
        self.rendered = 0
        """Frames rendered so far (kept or later dropped)."""
        self._seen = 0
        from hri_env.sim.bullet import silenced_output
        from hri_env.sim.world import BulletWorld

        with silenced_output(fds=(1,)):  # PyBullet's connect prints "argv[0]=" on stdout
            self._world: Any = BulletWorld.from_cell(cell)

    def add(self, frame: FrameResult, human: CapsuleSet, overlay: FrameOverlay) -> bool:
        """Offer one perception frame; render and keep it if it falls on the stride.

        Args:
            frame: The frame (its robot joint positions are drawn).
            human: The operator's body capsules at the frame (``body.capsules(...)``).
            overlay: What to draw over it.

        Returns:
            Whether the frame was kept.
        """
        index = self._seen
        self._seen += 1
        if index % self.stride:
            return False
        if len(self.frames) >= self.max_frames:
            self.frames, self.times_s = self.frames[::2], self.times_s[::2]
            self.stride *= 2
            if index % self.stride:
                return False
        self._world.set_robot_joint_positions(frame.robot.q_rad)
        self._world.set_human(human)
        from hri_env.sim.render import render_rgb

        width, height = self.size
        image = render_rgb(
            self._world, camera="overview", width=width, height=height, shadow=self.shadow
        )
        self.rendered += 1
        self.frames.append(draw_overlay(image, overlay))
        self.times_s.append(overlay.t_s)
        return True

    @property
    def playback_fps(self) -> float:
        """Frames per second that play the kept frames in real time."""
        return self.frame_rate_hz / self.stride

    def save(self, path: str | Path) -> Path:
        """Write the kept frames to ``path`` (``.gif`` or ``.mp4``), atomically.

        Raises:
            ValueError: With no frames, or a suffix other than :data:`VIDEO_FORMATS`.
            ImportError: Without the ``video`` extra's packages.
        """
        import imageio.v3 as iio  # the video extra

        from hri_env.fileio import atomic_path

        path = Path(path)
        suffix = path.suffix.lower()
        if suffix not in VIDEO_FORMATS:
            raise ValueError(f"a video file must end in {' or '.join(VIDEO_FORMATS)}: {path}")
        if not self.frames:
            raise ValueError("no frames to write")
        frames = np.stack(self.frames)
        with atomic_path(path) as temp:
            if suffix == ".gif":
                duration_ms = round(1000.0 / self.playback_fps)
                iio.imwrite(temp, frames, extension=".gif", duration=duration_ms, loop=0)
            else:
                iio.imwrite(
                    temp,
                    frames,
                    extension=".mp4",
                    plugin="FFMPEG",
                    fps=self.playback_fps,
                    codec="libx264",
                    macro_block_size=2,
                    output_params=["-f", "mp4"],
                )
        return path

    def close(self) -> None:
        """Release the rendering world."""
        if self._world is not None:
            self._world.close()
            self._world = None

    def __enter__(self) -> EpisodeVideo:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

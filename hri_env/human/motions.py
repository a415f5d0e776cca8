"""``motions:DIR``: recorded motion-capture clips as a randomized operator.

Each episode draws, from one generator seeded by a single draw of the episode's
``rng`` (like the scripted operators): which clip, the stature (uniform in the
cell's height range), mirroring (even odds), a speed warp (play rate uniform in
``SPEED_WARP_RANGE``), an extra turn (``YAW_RANGE_RAD``), a shift along the table
edge (``ALONG_RANGE_M``, kept inside the table's extent) and away from it
(``AWAY_RANGE_M``), and the start time (uniform over the clip). The clip is
imported (:mod:`hri_env.human.motion_import`) for that stature and placement and
played by :class:`~hri_env.human.replay.ReplayOperator` as a loop that runs the
clip forward and then backward (a palindrome: no jump where it wraps).

Clips are read as ``hri-env import-motion`` reads them: their glitches repaired
(:func:`~hri_env.human.motion_import.repair_glitches`, deterministic). A clip
that cannot be repaired (motion faster than a person's, not a short glitch) is
left out with a warning and listed in :attr:`MotionOperator.rejected`; a folder
with no plausible clip is refused.
"""

from __future__ import annotations

import functools
import math
import warnings
from pathlib import Path
from typing import Final, Unpack

import numpy as np

from hri_env.human.motion_import import (
    SYNTHESIZED_MASK,
    ImplausibleMotionError,
    MocapClip,
    Placement,
    mirror_keypoints,
    place,
    read_clip,
    retarget,
)
from hri_env.human.operator import OperatorLayout
from hri_env.human.replay import Recording, ReplayOperator
from hri_env.type_aliases import FloatArray

PREFIX: Final = "motions:"
SPEED_WARP_RANGE: Final = (0.8, 1.25)
YAW_RANGE_RAD: Final = (-math.radians(15.0), math.radians(15.0))
ALONG_RANGE_M: Final = (-0.25, 0.25)
AWAY_RANGE_M: Final = (0.0, 0.15)


def is_motions(name: object) -> bool:
    """Whether an operator name is a ``motions:DIR`` specification."""
    return isinstance(name, str) and name.startswith(PREFIX)


def clip_files(folder: str | Path) -> tuple[Path, ...]:
    """The BVH clips of a folder, sorted by name.

    Raises:
        ValueError: Not a folder, or no ``.bvh`` file in it.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"motions: {folder} is not a folder")
    files = tuple(sorted(folder.glob("*.bvh")))
    if not files:
        raise ValueError(f"motions: no .bvh clip in {folder}")
    return files


@functools.lru_cache(maxsize=8)
def _load(
    files: tuple[Path, ...], stamps: tuple[int, ...]
) -> tuple[tuple[MocapClip, ...], tuple[tuple[str, str], ...]]:
    del stamps  # part of the cache key only: a changed file is read again
    clips, rejected = [], []
    for f in files:
        try:
            clips.append(read_clip(f))
        except ImplausibleMotionError as exc:
            rejected.append((f.name, str(exc)))
    return tuple(clips), tuple(rejected)


def read_clips(folder: str | Path) -> tuple[tuple[MocapClip, ...], dict[str, str]]:
    """Every clip of a folder, glitches repaired, and the clips refused (name -> why).

    Cached per file version.

    Raises:
        ValueError: Not a folder, no ``.bvh`` file, or an unreadable clip.
    """
    files = clip_files(folder)
    clips, rejected = _load(files, tuple(f.stat().st_mtime_ns for f in files))
    return clips, dict(rejected)


def load_clips(folder: str | Path) -> tuple[MocapClip, ...]:
    """The plausible clips of a folder (see :func:`read_clips`)."""
    return read_clips(folder)[0]


def palindrome(t_s: FloatArray, keypoints_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The samples forward then backward, ending where they start (a seamless loop)."""
    back = keypoints_m[-2::-1]
    times = np.concatenate([t_s, t_s[-1] + np.cumsum(np.diff(t_s)[::-1])])
    return times, np.concatenate([keypoints_m, back])


class MotionOperator:
    """Recorded clips of a folder, randomized per episode (see the module docstring).

    Args:
        folder: A folder of BVH clips.
        table_edge_x_m: x of the table edge the operator works at (+x side).
        table_y_range_m: (min, max) y of the table.
        floor_z_m: Height of the floor.
        height_range_m: (min, max) stature.
        **_other: Other layout keys of the scripted operators (ignored).

    Attributes:
        clips: The clips played, glitches repaired (``clip.repair`` says what was done).
        rejected: Clip name -> why it was left out (motion it could not repair).

    Raises:
        ValueError: No plausible clip in the folder, an unreadable clip or a bad range.
    """

    def __init__(
        self,
        folder: str | Path,
        table_edge_x_m: float = 1.3,
        table_y_range_m: tuple[float, float] = (-0.6, 0.6),
        floor_z_m: float = -0.75,
        height_range_m: tuple[float, float] = (1.55, 1.95),
        **_other: object,
    ) -> None:
        self.folder = Path(folder)
        self.clips, self.rejected = read_clips(self.folder)
        for why in self.rejected.values():
            warnings.warn(f"motions: clip left out: {why}", UserWarning, stacklevel=2)
        if not self.clips:
            raise ValueError(
                f"motions: no plausible clip in {self.folder}: {'; '.join(self.rejected.values())}"
            )
        low, high = (float(v) for v in height_range_m)
        if not (math.isfinite(low) and math.isfinite(high) and 0 < low <= high):
            raise ValueError(
                f"height_range_m must be (min, max) with min <= max, got {height_range_m}"
            )
        self._height_range = (low, high)
        self._edge_x = float(table_edge_x_m)
        self._y_range = tuple(float(v) for v in table_y_range_m)
        self._floor_z = float(floor_z_m)
        self._replay: ReplayOperator | None = None
        self._height_m = 0.5 * (low + high)
        self.episode: dict[str, object] = {}

    @property
    def name(self) -> str:
        """``motions:<folder name>``."""
        return f"{PREFIX}{self.folder.name}"

    @property
    def height_m(self) -> float:
        """Stature in the current episode."""
        return self._height_m

    def reset(self, rng: np.random.Generator) -> None:
        """Draw the episode (one draw from ``rng``) and import its clip."""
        g = np.random.default_rng(int(rng.integers(2**63)))
        index = int(g.integers(len(self.clips)))
        clip = self.clips[index]
        height = float(g.uniform(*self._height_range))
        mirror = bool(g.random() < 0.5)
        warp = float(g.uniform(*SPEED_WARP_RANGE))
        yaw = float(g.uniform(*YAW_RANGE_RAD))
        y_low, y_high = self._y_range
        along = float(np.clip(g.uniform(*ALONG_RANGE_M), y_low, y_high))
        away = float(g.uniform(*AWAY_RANGE_M))
        start_fraction = float(g.random())
        keypoints = retarget(clip, height)
        if mirror:
            keypoints = mirror_keypoints(keypoints)
        placement = Placement(
            side="+x",
            edge_m=self._edge_x,
            floor_z_m=self._floor_z,
            offset_xy_m=(away, along),
            yaw_rad=yaw,
        )
        keypoints = place(keypoints, height, placement)
        t = np.arange(clip.frames, dtype=np.float64) * clip.frame_time_s / warp
        times, samples = palindrome(t, keypoints)
        recording = Recording(
            times,
            samples,
            np.ones(samples.shape[:2]),
            source=f"{self.folder.name}/{clip.name}",
            height_m=height,
            synthesized=SYNTHESIZED_MASK.copy(),
        )
        self._replay = ReplayOperator(
            recording, loop=True, start_s=start_fraction * float(times[-1]), name=self.name
        )
        self._height_m = height
        self.episode = {
            "clip": clip.name,
            "height_m": height,
            "mirrored": mirror,
            "speed_warp": warp,
            "yaw_rad": yaw,
            "offset_xy_m": (away, along),
            "start_s": start_fraction * float(times[-1]),
        }

    def keypoints_at(self, t_s: float) -> FloatArray:
        """(18, 3) keypoints at simulated time ``t_s`` since :meth:`reset`."""
        if self._replay is None:
            raise RuntimeError("MotionOperator.reset must be called first")
        return self._replay.keypoints_at(t_s)


def motion_operator(spec: str, **layout: Unpack[OperatorLayout]) -> MotionOperator:
    """The operator of a ``motions:DIR`` specification (layout as for scripted operators)."""
    if not is_motions(spec):
        raise ValueError(f"not a motions specification: {spec!r} (expected '{PREFIX}DIR')")
    return MotionOperator(spec[len(PREFIX) :], **layout)

"""RGB images of a :class:`~hri_env.sim.world.BulletWorld` with PyBullet's TinyRenderer.

Two cameras: ``sensor`` looks from the cell's RGB-D camera pose
(``layout.camera``) with the D435's vertical field of view; ``overview`` is a
fixed view from behind the robot's left shoulder that shows the table, the robot,
the camera pole and the operator's standby area.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numpy.typing import NDArray

from hri_env.sim.bullet import pybullet
from hri_env.sim.world import BulletWorld

CAMERAS: Final[tuple[str, ...]] = ("sensor", "overview")

SENSOR_VERTICAL_FOV_DEG: Final = 58.0
"""Intel RealSense D435 depth field of view, vertical (FACTS.md section 5)."""

OVERVIEW_EYE_M: Final = (-1.6, 2.4, 1.9)
OVERVIEW_TARGET_M: Final = (1.1, -0.1, -0.2)
OVERVIEW_VERTICAL_FOV_DEG: Final = 50.0

NEAR_M: Final = 0.06
"""Near clipping plane: beyond the camera's own housing (4.5 cm half width)."""
FAR_M: Final = 12.0
_UP: Final = (0.0, 0.0, 1.0)
_MAX_PIXELS: Final = 4096


def render_rgb(
    world: BulletWorld,
    camera: str = "sensor",
    width: int = 320,
    height: int = 240,
    *,
    shadow: bool = True,
) -> NDArray[np.uint8]:
    """Render the world's current pose.

    Args:
        world: The world to render (pending poses are applied first).
        camera: ``"sensor"`` or ``"overview"``.
        width: Image width in pixels (1 to 4096).
        height: Image height in pixels (1 to 4096).
        shadow: Cast shadows (about 3x the rendering time of an image without).

    Returns:
        (height, width, 3) RGB image.

    Raises:
        ValueError: On an unknown camera or an image size out of range.
    """
    if camera not in CAMERAS:
        raise ValueError(f"camera must be one of {', '.join(CAMERAS)}; got {camera!r}")
    for name, value in (("width", width), ("height", height)):
        if not isinstance(value, int | np.integer) or not 1 <= value <= _MAX_PIXELS:
            raise ValueError(f"{name} must be an integer in [1, {_MAX_PIXELS}], got {value!r}")
    if camera == "sensor":
        eye = world.layout.camera.position_m
        target = world.layout.camera.look_at_m
        fov_deg = SENSOR_VERTICAL_FOV_DEG
    else:
        eye, target, fov_deg = OVERVIEW_EYE_M, OVERVIEW_TARGET_M, OVERVIEW_VERTICAL_FOV_DEG
    client = world.client
    view = client.computeViewMatrix(eye, target, _UP)
    projection = client.computeProjectionMatrixFOV(fov_deg, width / height, NEAR_M, FAR_M)
    _, _, rgba, _, _ = client.getCameraImage(
        int(width),
        int(height),
        viewMatrix=view,
        projectionMatrix=projection,
        renderer=pybullet.ER_TINY_RENDERER,
        shadow=int(shadow),
        lightDirection=(1.0, 1.5, 3.0),
    )
    image = np.asarray(rgba, dtype=np.uint8).reshape(int(height), int(width), 4)
    return np.ascontiguousarray(image[:, :, :3])

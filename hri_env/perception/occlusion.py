"""Occlusion of keypoints: sight lines from the camera against capsules (robot, body).

A keypoint is hidden when the segment from the camera to it passes through an occluder
capsule (by more than a margin). Each keypoint may ignore some capsules (its own body
part: a wrist is not hidden by its own forearm). Near an occluder's silhouette a
keypoint can instead take the occluder's depth, as a depth camera behind an edge does.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hri_env.geometry import CapsuleSet, ray_segment_clearance
from hri_env.keypoints import COCO18
from hri_env.type_aliases import BoolArray, FloatArray

NUM_KEYPOINTS = len(COCO18)

IgnoreSets = Sequence[Sequence[int]]
"""For each COCO-18 keypoint, indices of capsules that may not hide it (its own body parts)."""
_IndexSets = tuple[tuple[int, ...], ...]


class Occlusion:
    """Hidden keypoints for one camera, with reused buffers and a cached ignore mask.

    Args:
        camera_position_m: (3,) the camera's optical centre, base frame.
        margin_m: A sight line must pass this deep into a capsule to be blocked.
        edge_band_m: Keypoints hidden by less than this take the occluder's depth instead
            of vanishing; None switches that off.
    """

    def __init__(
        self, camera_position_m: ArrayLike, *, margin_m: float, edge_band_m: float | None
    ) -> None:
        self.camera_position_m = np.asarray(camera_position_m, dtype=np.float64)
        self.margin_m = margin_m
        self.edge_band_m = edge_band_m
        self._ignore_cache: dict[tuple, FloatArray] = {}
        self._last_ignore: tuple[tuple[int, ...], tuple, FloatArray] | None = None
        self._stack_buffers: dict[tuple[int, ...], tuple[FloatArray, FloatArray, FloatArray]] = {}

    def hidden(
        self,
        kp: FloatArray,
        pc: FloatArray,
        occluders: Sequence[CapsuleSet],
        ignore: Sequence[IgnoreSets | None] | None,
    ) -> tuple[BoolArray, NDArray[np.intp] | None, FloatArray | None]:
        """Keypoints hidden by the occluders, and those seen at an occluder's depth.

        Args:
            kp: (18, 3) true keypoints, base frame.
            pc: (18, 3) the same in the camera frame.
            occluders: Capsule sets that can hide keypoints.
            ignore: Per occluder set, the capsules that may not hide each keypoint.

        Returns:
            ``(hidden, edge_rows, edge_depth_m)``: keypoints to drop; the keypoints hidden
            only by an occluder's edge (None when there are none or the option is off) and
            the camera depth of the occluder along their sight lines.
        """
        from hri_env.perception import sensor_kernel  # numba: never loaded by a parser

        starts, ends, radius = self._stack(occluders)
        clearance, along = ray_segment_clearance(
            self.camera_position_m, kp, starts, ends, radius, self.margin_m
        )
        if ignore is not None:
            clearance += self._ignore_offsets(occluders, ignore)
        hidden = np.empty(len(kp), dtype=np.bool_)
        depth_m = np.empty(len(kp))
        band = np.nan if self.edge_band_m is None else self.edge_band_m
        if not sensor_kernel.occluded(clearance, along, radius, pc, band, hidden, depth_m):
            return hidden, None, None
        rows = np.flatnonzero(~np.isnan(depth_m))
        return hidden, rows, depth_m[rows]

    def _stack(self, occluders: Sequence[CapsuleSet]) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The occluders' starts, ends and radii stacked, in buffers reused per set sizes.

        Copying into kept buffers costs a few slice assignments, where building a joined
        ``CapsuleSet`` costs about ten times more.
        """
        sizes = tuple(len(o) for o in occluders)
        buffers = self._stack_buffers.get(sizes)
        if buffers is None:
            total = sum(sizes)
            buffers = (np.empty((total, 3)), np.empty((total, 3)), np.empty(total))
            self._stack_buffers[sizes] = buffers
        starts, ends, radius = buffers
        low = 0
        for occluder, size in zip(occluders, sizes, strict=True):
            high = low + size
            starts[low:high] = occluder.start_m
            ends[low:high] = occluder.end_m
            radius[low:high] = occluder.radius_m
            low = high
        return buffers

    def _ignore_offsets(
        self, occluders: Sequence[CapsuleSet], ignore: Sequence[IgnoreSets | None]
    ) -> FloatArray:
        """(18, N): +inf for the capsules that may not hide each keypoint, else 0; cached."""
        if len(ignore) != len(occluders):
            raise ValueError(
                f"ignore must have one entry per occluder set ({len(occluders)}), got {len(ignore)}"
            )
        sizes = tuple(len(o) for o in occluders)
        # Fast path: the same index-set objects as last time (the simulation passes the body
        # model's constant tuples every frame); only kept for tuples, which cannot change.
        last = self._last_ignore
        if (
            last is not None
            and last[0] == sizes
            and len(last[1]) == len(ignore)
            and all(a is b for a, b in zip(last[1], ignore, strict=True))
        ):
            return last[2]
        key = (sizes, _hashable(ignore))
        mask = self._ignore_cache.get(key)
        if mask is None:
            mask = np.where(_build_ignore_mask(sizes, key[1]), np.inf, 0.0)
            self._ignore_cache[key] = mask
        immutable = all(sets is None or _all_tuples(sets) for sets in ignore)
        self._last_ignore = (sizes, tuple(ignore), mask) if immutable else None
        return mask


def _all_tuples(sets: IgnoreSets) -> bool:
    """Whether ``sets`` and every index set in it are tuples (so they cannot change)."""
    return type(sets) is tuple and all(type(indices) is tuple for indices in sets)


def _hashable(ignore: Sequence[IgnoreSets | None]) -> tuple[_IndexSets | None, ...]:
    """``ignore`` as nested tuples."""
    return tuple(None if sets is None else tuple(map(tuple, sets)) for sets in ignore)


def _build_ignore_mask(
    sizes: tuple[int, ...], ignore: tuple[tuple[tuple[int, ...], ...] | None, ...]
) -> BoolArray:
    """(18, sum(sizes)) mask from per-occluder, per-keypoint capsule index sets."""
    mask = np.zeros((NUM_KEYPOINTS, sum(sizes)), dtype=bool)
    offsets = np.cumsum((0, *sizes[:-1]))
    for i, (size, offset, sets) in enumerate(zip(sizes, offsets, ignore, strict=True)):
        if sets is None:
            continue
        if len(sets) != NUM_KEYPOINTS:
            raise ValueError(f"ignore[{i}] must hold one index set per keypoint, got {len(sets)}")
        for kp_index, indices in enumerate(sets):
            bad = [j for j in indices if not 0 <= j < size]
            if bad:
                raise ValueError(
                    f"ignore[{i}][{kp_index}]: capsule index {bad[0]} outside [0, {size})"
                )
            mask[kp_index, [offset + j for j in indices]] = True
    return mask

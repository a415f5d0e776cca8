"""Human body model: COCO-18 keypoints -> one capsule per body part.

Each part carries its ISO/TS 15066 Annex A body region and its mass.
The parts (``PART_NAMES``) and how each is built from the keypoints:

- ``skull`` (skull_forehead): sphere at the midpoint of the ears, or at the mean of
  the head keypoints present when an ear is missing.
- ``face`` (face): smaller sphere half-way from the skull centre to the mean of nose
  and eyes, so it covers the front of the head; the skull sphere covers the rest.
- ``neck`` (neck): from the neck keypoint half-way to the skull centre.
- ``shoulders`` (back_shoulders): between the two shoulder keypoints.
- ``chest`` / ``abdomen`` (chest / abdomen): along the trunk axis from the neck keypoint
  to the hip midpoint, 30-55 % and 55-85 % of the way down.
- ``pelvis`` (pelvis): between the hips, shortened by its radius at each end.
- ``*_upper_arm``, ``*_forearm``: shoulder-elbow and elbow-wrist.
- ``*_hand``: from the wrist along the forearm direction, so that the fingertips
  (hand length beyond the wrist) lie on its surface; a sphere at the wrist when the
  elbow is missing.
- ``*_thigh``, ``*_lower_leg``: hip-knee and knee-ankle.

A part whose keypoints are missing (NaN) is absent: its end points are NaN.
"""

from __future__ import annotations

import math
from typing import Final, cast

import numpy as np

from hri_env.geometry import CapsuleSet
from hri_env.human.anthropometry import Anthropometry
from hri_env.keypoints import COCO18, COCO18_INDEX
from hri_env.type_aliases import BoolArray, FloatArray

PART_NAMES: Final[tuple[str, ...]] = (
    "skull",
    "face",
    "neck",
    "shoulders",
    "chest",
    "abdomen",
    "pelvis",
    "r_upper_arm",
    "r_forearm",
    "l_upper_arm",
    "l_forearm",
    "r_thigh",
    "r_lower_leg",
    "l_thigh",
    "l_lower_leg",
    "r_hand",
    "l_hand",
)
"""Body parts, in the order of the capsule set."""

PART_KINDS: Final[tuple[str, ...]] = tuple(
    n.removeprefix("r_").removeprefix("l_") for n in PART_NAMES
)
"""Kind of each part (left and right limbs share one), keys of the anthropometry tables."""

_REGION_OF_KIND: Final[dict[str, str]] = {
    "skull": "skull_forehead",
    "face": "face",
    "neck": "neck",
    "shoulders": "back_shoulders",
    "chest": "chest",
    "abdomen": "abdomen",
    "pelvis": "pelvis",
    "upper_arm": "upper_arm",
    "forearm": "lower_arm",
    "hand": "hand",
    "thigh": "thigh",
    "lower_leg": "lower_leg",
}

PART_REGIONS: Final[tuple[str, ...]] = tuple(_REGION_OF_KIND[k] for k in PART_KINDS)
"""ISO/TS 15066 Annex A body region of each part (snake_case names of ``standard.pfl``)."""

PART_INDEX: Final[dict[str, int]] = {name: i for i, name in enumerate(PART_NAMES)}

_KEYPOINT_PART_NAMES: Final[dict[str, tuple[str, ...]]] = {
    "nose": ("skull", "face"),
    "neck": ("neck", "shoulders", "chest"),
    "r_shoulder": ("shoulders", "r_upper_arm"),
    "r_elbow": ("r_upper_arm", "r_forearm"),
    "r_wrist": ("r_forearm", "r_hand"),
    "l_shoulder": ("shoulders", "l_upper_arm"),
    "l_elbow": ("l_upper_arm", "l_forearm"),
    "l_wrist": ("l_forearm", "l_hand"),
    "r_hip": ("pelvis", "r_thigh"),
    "r_knee": ("r_thigh", "r_lower_leg"),
    "r_ankle": ("r_lower_leg",),
    "l_hip": ("pelvis", "l_thigh"),
    "l_knee": ("l_thigh", "l_lower_leg"),
    "l_ankle": ("l_lower_leg",),
    "r_eye": ("skull", "face"),
    "l_eye": ("skull", "face"),
    "r_ear": ("skull",),
    "l_ear": ("skull",),
}

KEYPOINT_PARTS: Final[tuple[tuple[int, ...], ...]] = tuple(
    tuple(PART_INDEX[p] for p in _KEYPOINT_PART_NAMES[k]) for k in COCO18
)
"""For each COCO-18 keypoint, the parts it lies in (for self-occlusion tests, which must
not let a keypoint's own parts hide it)."""

_K = COCO18_INDEX
_EARS = np.array([_K["r_ear"], _K["l_ear"]])
_HEAD = np.array([_K["nose"], _K["r_eye"], _K["l_eye"], _K["r_ear"], _K["l_ear"]])
_FACE = np.array([_K["nose"], _K["r_eye"], _K["l_eye"]])
_ELBOWS = np.array([_K["r_elbow"], _K["l_elbow"]])
_WRISTS = np.array([_K["r_wrist"], _K["l_wrist"]])
_HANDS: Final = slice(PART_INDEX["r_hand"], PART_INDEX["l_hand"] + 1)

_CHEST_SPAN: Final = (0.30, 0.55)
_ABDOMEN_SPAN: Final = (0.55, 0.85)
_NECK_REACH: Final = 0.5
_FACE_REACH: Final = 0.5
_N_PARTS: Final = len(PART_NAMES)


def _part_weights(body: Anthropometry) -> FloatArray:
    """Weights (2N + 2, 18) that combine keypoints into part end points.

    Rows: start points of all parts, end points, then the two forearm vectors
    (wrist - elbow). Everything but the hand ends is linear in the keypoints when none is missing;
    the hand end rows hold the wrist and are extended along the forearm afterwards.
    """

    def point(**weights: float) -> FloatArray:
        row = np.zeros(len(COCO18))
        for name, w in weights.items():
            row[_K[name]] += w
        return row

    def trunk(f: float) -> FloatArray:
        return point(neck=1.0 - f, r_hip=0.5 * f, l_hip=0.5 * f)

    skull = point(r_ear=0.5, l_ear=0.5)
    face = (1 - _FACE_REACH) * skull + _FACE_REACH * point(nose=1 / 3, r_eye=1 / 3, l_eye=1 / 3)
    pelvis_f = body.radius_m("pelvis") / body.hip_width_m
    rows = {
        "skull": (skull, skull),
        "face": (face, face),
        "neck": (point(neck=1), (1 - _NECK_REACH) * point(neck=1) + _NECK_REACH * skull),
        "shoulders": (point(r_shoulder=1), point(l_shoulder=1)),
        "chest": (trunk(_CHEST_SPAN[0]), trunk(_CHEST_SPAN[1])),
        "abdomen": (trunk(_ABDOMEN_SPAN[0]), trunk(_ABDOMEN_SPAN[1])),
        "pelvis": (
            point(r_hip=1 - pelvis_f, l_hip=pelvis_f),
            point(r_hip=pelvis_f, l_hip=1 - pelvis_f),
        ),
    }
    for side in ("r", "l"):
        shoulder, elbow, wrist = (f"{side}_{j}" for j in ("shoulder", "elbow", "wrist"))
        hip, knee, ankle = (f"{side}_{j}" for j in ("hip", "knee", "ankle"))
        rows[f"{side}_upper_arm"] = (point(**{shoulder: 1}), point(**{elbow: 1}))
        rows[f"{side}_forearm"] = (point(**{elbow: 1}), point(**{wrist: 1}))
        rows[f"{side}_hand"] = (point(**{wrist: 1}), point(**{wrist: 1}))
        rows[f"{side}_thigh"] = (point(**{hip: 1}), point(**{knee: 1}))
        rows[f"{side}_lower_leg"] = (point(**{knee: 1}), point(**{ankle: 1}))
    forearms = [point(r_wrist=1, r_elbow=-1), point(l_wrist=1, l_elbow=-1)]
    return np.array([rows[n][0] for n in PART_NAMES] + [rows[n][1] for n in PART_NAMES] + forearms)


class BodyModel:
    """Capsules of one person's body parts, from COCO-18 keypoints.

    Args:
        height_m: Stature; sets the radii and the hand length.
        mass_kg: Body mass; None uses the default body-mass index.

    Attributes:
        anthropometry: Dimensions of the person.
        names: Part names (``PART_NAMES``).
        regions: ISO/TS 15066 region of each part (``PART_REGIONS``).
        radius_m: (N,) radius of each part.
        mass_kg: (N,) mass of each part; they sum to the body mass.
        keypoint_parts: For each keypoint, the indices of the parts it lies in.
    """

    names: tuple[str, ...] = PART_NAMES
    regions: tuple[str, ...] = PART_REGIONS
    keypoint_parts: tuple[tuple[int, ...], ...] = KEYPOINT_PARTS

    def __init__(self, height_m: float, mass_kg: float | None = None) -> None:
        self.anthropometry = Anthropometry(height_m, mass_kg)
        body = self.anthropometry
        self.radius_m = np.array([body.radius_m(k) for k in PART_KINDS])
        self.radius_m.flags.writeable = False
        self.mass_kg = np.array([body.mass_kg_of(k) for k in PART_KINDS])
        self.mass_kg.flags.writeable = False
        self._weights = _part_weights(body)
        self._support = (self._weights != 0).astype(float)
        self._hand_extent_m = body.hand_m - body.radius_m("hand")
        nan = np.full((_N_PARTS, 3), np.nan)
        nan.flags.writeable = False
        self._absent = CapsuleSet(PART_NAMES, nan, nan, self.radius_m)
        """The parts when every keypoint is missing (shared, read-only)."""

    @property
    def height_m(self) -> float:
        """Stature of the person."""
        return self.anthropometry.height_m

    def capsules(self, keypoints_m: FloatArray) -> CapsuleSet:
        """Capsules of the body parts for one set of keypoints.

        Args:
            keypoints_m: (18, 3) COCO-18 keypoints; NaN rows are missing keypoints.

        Returns:
            The parts as a ``CapsuleSet`` named by part; absent parts have NaN end points.

        Raises:
            ValueError: The array does not have shape (18, 3).
        """
        kp = np.asarray(keypoints_m, dtype=float)
        if kp.shape != (len(COCO18), 3):
            raise ValueError(f"keypoints_m must have shape (18, 3), got {kp.shape}")
        complete = math.isfinite(kp.sum())
        if not complete and np.isnan(kp).all():
            return self._absent  # nobody: every part absent
        ends = self._weights @ kp if complete else self._ends_with_missing(kp)
        start, end, forearm = ends[:_N_PARTS], ends[_N_PARTS:-2], ends[-2:]
        end[_HANDS] = _hand_ends(forearm.tolist(), end[_HANDS].tolist(), self._hand_extent_m)
        return CapsuleSet(PART_NAMES, start, end, self.radius_m)

    def capsules_many(self, keypoints_m: FloatArray) -> list[CapsuleSet]:
        """:meth:`capsules` of several keypoint sets at once, bit for bit.

        One product for all sets when none misses a keypoint (else one set at a time).

        Args:
            keypoints_m: (N, 18, 3) COCO-18 keypoints.

        Raises:
            ValueError: The array does not have shape (N, 18, 3).
        """
        kp = np.asarray(keypoints_m, dtype=float)
        if kp.ndim != 3 or kp.shape[1:] != (len(COCO18), 3):
            raise ValueError(f"keypoints_m must have shape (N, 18, 3), got {kp.shape}")
        if not math.isfinite(kp.sum()):
            return [self.capsules(k) for k in kp]
        ends = self._weights @ kp
        starts, end = ends[:, :_N_PARTS], ends[:, _N_PARTS:-2]
        forearms, wrists = ends[:, -2:].tolist(), end[:, _HANDS].tolist()
        for i, (forearm, wrist) in enumerate(zip(forearms, wrists, strict=True)):
            end[i, _HANDS] = _hand_ends(forearm, wrist, self._hand_extent_m)
        return [
            CapsuleSet(PART_NAMES, s, e, self.radius_m) for s, e in zip(starts, end, strict=True)
        ]

    def _ends_with_missing(self, kp: FloatArray) -> FloatArray:
        """End points when keypoints are missing.

        Parts that need a missing keypoint become NaN, the head falls back to the
        keypoints it has, and a forearm without its elbow gives a zero vector (the
        hand becomes a sphere at the wrist).
        """
        missing = ~cast(BoolArray, np.isfinite(kp).all(axis=1))  # (18,), not a scalar
        filled = np.where(missing[:, None], 0.0, kp)
        ends = self._weights @ filled
        bad = (self._support @ missing) > 0
        part_bad = bad[:_N_PARTS] | bad[_N_PARTS:-2]
        ends[:_N_PARTS][part_bad] = np.nan
        ends[_N_PARTS:-2][part_bad] = np.nan
        ends[-2:][bad[-2:]] = 0.0
        head_present = [not m for m in missing[_HEAD].tolist()]
        if all(head_present):
            return ends
        # Fall back to the head keypoints present (nose, eyes, ears in _HEAD order).
        count = sum(head_present)
        if head_present[3] and head_present[4]:
            skull = 0.5 * (kp[_EARS[0]] + kp[_EARS[1]])
        elif count:
            skull = filled[_HEAD].sum(axis=0) / count
        else:
            skull = np.full(3, np.nan)
        face_count = sum(head_present[:3])
        face = filled[_FACE].sum(axis=0) / face_count if face_count else np.full(3, np.nan)
        neck = kp[_K["neck"]]
        skull_i, face_i, neck_i = PART_INDEX["skull"], PART_INDEX["face"], PART_INDEX["neck"]
        ends[skull_i] = ends[_N_PARTS + skull_i] = skull
        ends[face_i] = ends[_N_PARTS + face_i] = skull + _FACE_REACH * (face - skull)
        ends[neck_i] = neck
        ends[_N_PARTS + neck_i] = neck + _NECK_REACH * (skull - neck) if count else neck
        return ends


def _hand_ends(
    forearms: list[list[float]], wrists: list[list[float]], extent_m: float
) -> list[tuple[float, float, float]]:
    """End points of the two hands: ``extent_m`` beyond the wrist along the forearm.

    On Python floats: for two hands they beat five numpy calls on (2, 3) arrays. A
    forearm of zero length (elbow missing) leaves the hand a sphere at the wrist.
    """
    hands = []
    for (x, y, z), (wx, wy, wz) in zip(forearms, wrists, strict=True):
        length_sq = x * x + y * y + z * z
        scale = extent_m / math.sqrt(length_sq) if length_sq > 1e-18 else 0.0
        hands.append((wx + x * scale, wy + y * scale, wz + z * scale))
    return hands


def grasp_points(keypoints_m: FloatArray, body: Anthropometry) -> FloatArray:
    """Middle of each hand (right, left), half a hand length beyond the wrist.

    Args:
        keypoints_m: (..., 18, 3) keypoints.
        body: Dimensions of the person.

    Returns:
        (..., 2, 3) grasp points along the forearm direction.
    """
    kp = np.asarray(keypoints_m, dtype=float)
    wrists = kp[..., _WRISTS, :]
    forearm = wrists - kp[..., _ELBOWS, :]
    length = np.linalg.norm(forearm, axis=-1, keepdims=True)
    return wrists + forearm * (body.grasp_offset_m / length)


def present_parts(capsules: CapsuleSet) -> np.ndarray:
    """Boolean mask of the parts that are present (finite end points)."""
    starts = cast(BoolArray, np.isfinite(capsules.start_m).all(axis=1))  # (P,), not a scalar
    return starts & np.isfinite(capsules.end_m).all(axis=1)

"""Keypoint recordings: the file format, a recorder and a replay operator.

A recording is an NPZ file (``numpy.savez_compressed``) holding:

==================  ==============  ==================================================
array               shape, dtype    meaning
==================  ==============  ==================================================
``format_version``  (), int         ``FORMAT_VERSION`` (1)
``frame``           (), str         ``"robot_base"``: positions are in the robot base frame
``keypoint_names``  (18,), str      ``hri_env.keypoints.COCO18``, in that order
``t_s``             (T,), float     sample times in seconds, strictly increasing, T >= 1
``keypoints_m``     (T, 18, 3)      positions in metres; NaN rows are missing keypoints
``confidence``      (T, 18)         detection confidence in [0, 1] (1 for simulated truth)
``source``          (), str         optional: what produced it (free text)
``height_m``        (), float       optional: the person's stature (NaN if unknown)
``synthesized``     (18,), bool     optional: keypoints made up rather than measured
                                    (e.g. legs and face of an imported upper-body clip)
==================  ==============  ==================================================

Why NPZ: it is numpy's own container (no extra dependency), float64 values round
trip bit for bit, it is compressed, it loads without pickle (``allow_pickle=False``,
so opening a file cannot run code), and being a zip of ``.npy`` arrays with a
documented header it is readable from other languages.
"""

from __future__ import annotations

import dataclasses
import math
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np

from hri_env.config import ConfigError
from hri_env.fileio import atomic_path
from hri_env.human.anthropometry import (
    FOREARM_FRACTION,
    MAX_HEIGHT_M,
    MIN_HEIGHT_M,
    REFERENCE_HEIGHT_M,
    UPPER_ARM_FRACTION,
)
from hri_env.human.operator import check_time
from hri_env.keypoints import COCO18, COCO18_INDEX
from hri_env.type_aliases import FloatArray

FORMAT_VERSION: Final = 1
FRAME: Final = "robot_base"
REQUIRED_ARRAYS: Final = (
    "format_version",
    "frame",
    "keypoint_names",
    "t_s",
    "keypoints_m",
    "confidence",
)
OPTIONAL_ARRAYS: Final = ("source", "height_m", "synthesized")
_N: Final = len(COCO18)


@dataclass(frozen=True)
class Recording:
    """A validated keypoint recording (see the module docstring for the fields).

    Attributes:
        t_s: (T,) strictly increasing sample times.
        keypoints_m: (T, 18, 3) positions in the base frame, NaN where missing.
        confidence: (T, 18) confidences in [0, 1].
        source: Free text: what produced the recording.
        height_m: Stature of the person, or None if unknown.
        synthesized: (18,) bool, True for keypoints that were made up rather than
            measured; all False when not stated.
    """

    t_s: FloatArray
    keypoints_m: FloatArray
    confidence: FloatArray
    source: str = ""
    height_m: float | None = None
    synthesized: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(_N, dtype=bool))

    def __post_init__(self) -> None:
        _check_samples(self.t_s, self.keypoints_m, self.confidence, self.height_m, "<memory>")
        _check_synthesized(np.asarray(self.synthesized), "<memory>")

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of the file format."""
        return {
            "format_version": np.array(FORMAT_VERSION),
            "frame": np.array(FRAME),
            "keypoint_names": np.array(COCO18),
            "t_s": self.t_s,
            "keypoints_m": self.keypoints_m,
            "confidence": self.confidence,
            "source": np.array(self.source),
            "height_m": np.array(np.nan if self.height_m is None else self.height_m),
            "synthesized": np.asarray(self.synthesized, dtype=bool),
        }


def _check_synthesized(synthesized: np.ndarray, path: str | Path) -> None:
    if synthesized.dtype != bool or synthesized.shape != (_N,):
        raise ConfigError(
            path,
            "synthesized",
            f"must be ({_N},) booleans, got {synthesized.dtype} of shape {synthesized.shape}",
        )


def _numeric(array: np.ndarray, path: str | Path, key: str, shape: tuple[int, ...]) -> None:
    if array.dtype.kind not in "iuf":
        raise ConfigError(path, key, f"must hold real numbers, got dtype {array.dtype}")
    if array.shape != shape:
        raise ConfigError(path, key, f"must have shape {shape}, got {array.shape}")


def _check_samples(
    t_s: np.ndarray,
    keypoints_m: np.ndarray,
    confidence: np.ndarray,
    height_m: float | None,
    path: str | Path,
) -> None:
    """Check shapes, values and time order; raise ConfigError naming the array."""
    if t_s.ndim != 1 or len(t_s) == 0:
        raise ConfigError(path, "t_s", f"must have shape (T,) with T >= 1, got {t_s.shape}")
    n = len(t_s)
    _numeric(t_s, path, "t_s", (n,))
    _numeric(keypoints_m, path, "keypoints_m", (n, _N, 3))
    _numeric(confidence, path, "confidence", (n, _N))
    if not np.isfinite(t_s).all():
        raise ConfigError(path, "t_s", "must be finite")
    steps = np.diff(t_s)
    if (steps <= 0).any():
        i = int(np.argmax(steps <= 0)) + 1
        raise ConfigError(
            path,
            "t_s",
            f"must be strictly increasing; sample {i} ({t_s[i]:g} s) follows {t_s[i - 1]:g} s",
        )
    if np.isinf(keypoints_m).any():
        raise ConfigError(path, "keypoints_m", "must be finite or NaN (missing), got infinity")
    if not (np.isfinite(confidence).all() and (confidence >= 0).all() and (confidence <= 1).all()):
        raise ConfigError(path, "confidence", "must lie within [0, 1]")
    if height_m is not None and not (
        math.isfinite(height_m) and MIN_HEIGHT_M <= height_m <= MAX_HEIGHT_M
    ):
        raise ConfigError(
            path,
            "height_m",
            f"must be within [{MIN_HEIGHT_M}, {MAX_HEIGHT_M}] m or NaN, got {height_m}",
        )


def _string(arrays: Mapping[str, np.ndarray], key: str, path: str | Path) -> str:
    value = arrays[key]
    if value.shape != () or value.dtype.kind != "U":
        raise ConfigError(path, key, f"must be a string, got {value.dtype} of shape {value.shape}")
    return str(value)


def recording_from_arrays(arrays: Mapping[str, np.ndarray], path: str | Path) -> Recording:
    """Validate the arrays of a recording file.

    Args:
        arrays: Array name -> array, as loaded.
        path: The file, for error messages.

    Raises:
        ConfigError: A missing array, a wrong version, frame or keypoint names, a
            wrong shape, or times that are not strictly increasing.
    """
    for key in REQUIRED_ARRAYS:
        if key not in arrays:
            raise ConfigError(
                path, key, f"missing array (a recording needs {', '.join(REQUIRED_ARRAYS)})"
            )
    version = arrays["format_version"]
    if version.shape != () or version.dtype.kind not in "iu" or int(version) != FORMAT_VERSION:
        raise ConfigError(
            path,
            "format_version",
            f"unsupported version {version!r}; this reader knows {FORMAT_VERSION}",
        )
    frame = _string(arrays, "frame", path)
    if frame != FRAME:
        raise ConfigError(path, "frame", f"must be '{FRAME}', got '{frame}'")
    names = arrays["keypoint_names"]
    if names.dtype.kind != "U" or tuple(names.tolist()) != COCO18:
        raise ConfigError(
            path, "keypoint_names", f"must be the COCO-18 names in order ({', '.join(COCO18)})"
        )
    source = _string(arrays, "source", path) if "source" in arrays else ""
    height_m: float | None = None
    if "height_m" in arrays:
        height = arrays["height_m"]
        if height.shape != () or height.dtype.kind != "f":
            raise ConfigError(path, "height_m", "must be a scalar float (NaN if unknown)")
        height_m = None if math.isnan(float(height)) else float(height)
    t_s = np.asarray(arrays["t_s"])
    keypoints = np.asarray(arrays["keypoints_m"])
    confidence = np.asarray(arrays["confidence"])
    _check_samples(t_s, keypoints, confidence, height_m, path)
    synthesized = np.zeros(_N, dtype=bool)
    if "synthesized" in arrays:
        synthesized = np.asarray(arrays["synthesized"])
        _check_synthesized(synthesized, path)
    return Recording(
        t_s.astype(float),
        keypoints.astype(float),
        confidence.astype(float),
        source,
        height_m,
        synthesized,
    )


def load_recording(path: str | Path) -> Recording:
    """Read and validate a recording file.

    Raises:
        ConfigError: The file is missing, not an NPZ file, or not a valid recording;
            the message names the file and the array.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(path, "<file>", "file not found")
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise ConfigError(path, "<file>", "not an NPZ archive (it holds a single array)")
        with data:
            arrays = {key: data[key] for key in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(path, "<file>", f"not a readable NPZ recording: {exc}") from None
    return recording_from_arrays(arrays, path)


def save_recording(path: str | Path, recording: Recording) -> None:
    """Write a recording atomically (temporary file in the same folder, then rename).

    Args:
        path: Destination; written exactly there (no suffix is added).
        recording: What to write.
    """
    arrays: dict[str, Any] = recording.arrays()  # numpy's stub reads ** as allow_pickle too
    with atomic_path(path) as temp, temp.open("wb") as f:
        np.savez_compressed(f, **arrays)


class KeypointRecorder:
    """Collects keypoint samples and writes them as a recording.

    Args:
        source: Free text stored with the recording.
        height_m: Stature of the person, if known.
    """

    def __init__(self, source: str = "", height_m: float | None = None) -> None:
        self.source = source
        self.height_m = height_m
        self._t: list[float] = []
        self._keypoints: list[FloatArray] = []
        self._confidence: list[FloatArray] = []

    def __len__(self) -> int:
        return len(self._t)

    def record(
        self, t_s: float, keypoints_m: FloatArray, confidence: FloatArray | None = None
    ) -> None:
        """Add one sample.

        Args:
            t_s: Sample time, later than the previous one.
            keypoints_m: (18, 3) positions, NaN rows for missing keypoints.
            confidence: (18,) in [0, 1]; default 1 for present and 0 for missing keypoints.

        Raises:
            ValueError: Bad shape or values, or a time not after the previous sample.
        """
        t = float(t_s)
        if not math.isfinite(t) or (self._t and t <= self._t[-1]):
            last = f" (previous sample at {self._t[-1]:g} s)" if self._t else ""
            raise ValueError(
                f"t_s must be finite and increase from sample to sample, got {t_s}{last}"
            )
        kp = np.array(keypoints_m, dtype=float)
        if kp.shape != (_N, 3) or np.isinf(kp).any():
            raise ValueError(
                f"keypoints_m must be (18, 3) finite or NaN values, got shape {kp.shape}"
            )
        if confidence is None:
            conf = np.isfinite(kp).all(axis=1).astype(float)
        else:
            conf = np.array(confidence, dtype=float)
            if conf.shape != (_N,) or not (
                np.isfinite(conf).all() and (conf >= 0).all() and (conf <= 1).all()
            ):
                raise ValueError(f"confidence must be (18,) values in [0, 1], got {confidence!r}")
        self._t.append(t)
        self._keypoints.append(kp)
        self._confidence.append(conf)

    def recording(self) -> Recording:
        """The samples so far as a :class:`Recording`.

        Raises:
            ValueError: Nothing was recorded.
        """
        if not self._t:
            raise ValueError("nothing recorded yet")
        return Recording(
            np.array(self._t),
            np.stack(self._keypoints),
            np.stack(self._confidence),
            self.source,
            self.height_m,
        )

    def save(self, path: str | Path) -> None:
        """Write the samples atomically to ``path`` (see :func:`save_recording`)."""
        save_recording(path, self.recording())


def estimate_height_m(keypoints_m: FloatArray) -> float:
    """Stature from the median upper-arm and forearm lengths of a recording.

    Args:
        keypoints_m: (T, 18, 3) keypoints.

    Returns:
        The estimate, clipped to the valid stature range; 1.75 m when no arm segment
        is ever visible.
    """
    estimates = []
    for side in ("r", "l"):
        chain = [COCO18_INDEX[f"{side}_{j}"] for j in ("shoulder", "elbow", "wrist")]
        for (a, b), fraction in zip(
            ((chain[0], chain[1]), (chain[1], chain[2])),
            (UPPER_ARM_FRACTION, FOREARM_FRACTION),
            strict=True,
        ):
            lengths = np.linalg.norm(keypoints_m[:, a] - keypoints_m[:, b], axis=1)
            estimates.extend((lengths[np.isfinite(lengths)] / fraction).tolist())
    if not estimates:
        return REFERENCE_HEIGHT_M
    return float(np.clip(np.median(estimates), MIN_HEIGHT_M, MAX_HEIGHT_M))


class ReplayOperator:
    """Plays a recording back as an operator.

    Simulated time t maps to recording time ``start_s + t`` (``start_s`` defaults to
    the first sample). Between samples positions are interpolated linearly per
    keypoint; a keypoint missing at either neighbouring sample is missing (NaN). At
    a sample time the sample is returned exactly.

    Outside the recorded range: with ``loop`` the recording repeats with period
    ``t_s[-1] - t_s[0]`` (the last sample is then replaced by the first: make the
    recording end where it starts); otherwise ``outside="nan"`` (default) gives NaN
    keypoints (nobody there) and ``outside="hold"`` holds the first/last sample.

    Args:
        path: The recording file, or a :class:`Recording` held in memory.
        loop: Repeat the recording.
        outside: "nan" or "hold", used when not looping.
        start_s: Recording time at simulated time 0; None for the first sample.
        name: The operator's name; default ``replay:<file name>``.

    Raises:
        ConfigError: The file is missing or not a valid recording.
        ValueError: A bad ``outside`` or ``start_s``.
    """

    def __init__(
        self,
        path: str | Path | Recording,
        loop: bool = False,
        outside: Literal["nan", "hold"] = "nan",
        start_s: float | None = None,
        name: str | None = None,
    ) -> None:
        if outside not in ("nan", "hold"):
            raise ValueError(f"outside must be 'nan' or 'hold', got {outside!r}")
        if isinstance(path, Recording):
            self.path = Path(path.source or "<memory>")
            self.recording = path
        else:
            self.path = Path(path)
            self.recording = load_recording(self.path)
        self._name = f"replay:{self.path.name}" if name is None else name
        t = self.recording.t_s
        self._t = t
        self._keypoints = self.recording.keypoints_m
        self._start_s = float(t[0]) if start_s is None else float(start_s)
        if not math.isfinite(self._start_s):
            raise ValueError(f"start_s must be finite, got {start_s}")
        self._loop = loop
        self._outside = outside
        self._period_s = float(t[-1] - t[0])
        height = self.recording.height_m
        self._height_m = estimate_height_m(self._keypoints) if height is None else height

    @property
    def name(self) -> str:
        """``replay:<file name>`` unless named otherwise."""
        return self._name

    @property
    def height_m(self) -> float:
        """Stature from the file's metadata, else estimated from the arm segments."""
        return self._height_m

    def reset(self, rng: np.random.Generator) -> None:
        """Nothing to randomize: a replay is the same every episode."""

    def keypoints_at(self, t_s: float) -> FloatArray:
        """(18, 3) keypoints at simulated time ``t_s`` (see the class docstring)."""
        t = self._start_s + check_time(t_s)
        first, last = float(self._t[0]), float(self._t[-1])
        if self._loop:
            t = first + ((t - first) % self._period_s if self._period_s > 0 else 0.0)
        elif t < first or t > last:
            if self._outside == "nan":
                return np.full((_N, 3), np.nan)
            t = min(max(t, first), last)
        i = int(np.searchsorted(self._t, t, side="right")) - 1
        i = max(i, 0)
        if i == len(self._t) - 1 or self._t[i] == t:
            return self._keypoints[i].copy()
        w = (t - self._t[i]) / (self._t[i + 1] - self._t[i])
        return self._keypoints[i] + w * (self._keypoints[i + 1] - self._keypoints[i])

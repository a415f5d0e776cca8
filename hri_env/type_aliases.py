"""Type aliases shared by the package (layer L0): numpy arrays by element type."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
"""An array of float64 (positions in m, speeds in m/s, times in s, ...)."""

BoolArray = NDArray[np.bool_]
"""A boolean mask."""

IntArray = NDArray[np.intp]
"""An array of indices."""

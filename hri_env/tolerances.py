"""Numerical tolerances of the geometry, shared by its numpy functions and compiled kernels."""

from __future__ import annotations

DEGENERATE_LENGTH_SQ_M2 = 1e-18
"""Segments shorter than 1 nm are treated as points."""
PARALLEL_SIN_SQ = 1e-12
"""Segments whose directions differ by less than 1 µrad are treated as parallel."""
TINY = 1e-300
"""Keeps a divisor of parallel segments' closest-point parameter positive."""
TOUCHING_M = 1e-12
"""Axes closer than this touch: a pair's normal then runs from centre to centre."""

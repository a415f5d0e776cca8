"""Array helpers of the batched core: rows of the cells along a leading axis."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray


def stack_rows(arrays: Sequence[NDArray]) -> NDArray:
    """Arrays of one shape along a new leading (cell) axis; one array: a view of it.

    Example:
        >>> a = np.zeros(3)
        >>> stack_rows([a, a]).shape, np.shares_memory(stack_rows([a]), a)
        ((2, 3), True)
    """
    return arrays[0][None] if len(arrays) == 1 else np.stack(arrays)


__all__ = ["stack_rows"]

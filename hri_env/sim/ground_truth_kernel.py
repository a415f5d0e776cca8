"""Each part's closest robot link over N pair-distance matrices, compiled (numba).

The ground truth asks of every sample which link is closest to each body part and which
part is closest overall (``GroundTruth._closest``). As numpy calls (a NaN test, two
argmins, a gather) these cost some 8 us a sample; here one call answers a vector env's
cells in numpy's order: ``argmin``'s first of equal values, an absent part's NaN column
counted as +inf.
"""

from __future__ import annotations

import math

import numba

from hri_env.type_aliases import BoolArray, FloatArray, IntArray


@numba.njit(cache=True, nogil=True)
def closest_parts(
    distance_m: FloatArray,
    rows: IntArray,
    part_distance_m: FloatArray,
    column: IntArray,
    all_present: BoolArray,
) -> None:
    """Per cell, each part's closest link and the closest part.

    Args:
        distance_m: (N, L, P) pair distances (an absent part's column is NaN).
        rows: (N, P) out: each part's closest link (the first of equal distances; 0 for
            an absent part).
        part_distance_m: (N, P) out: its distance (NaN for an absent part).
        column: (N,) out: the closest part (the first of equal distances); -1 when no
            part is present.
        all_present: (N,) out: whether every part is present (no NaN distance).
    """
    cells, links, parts = distance_m.shape
    for n in range(cells):
        complete = True
        best_part, best_distance = -1, math.inf
        for p in range(parts):
            row, least = 0, math.inf
            for link in range(links):
                value = distance_m[n, link, p]
                if value != value:
                    complete = False
                    value = math.inf
                if link == 0 or value < least:
                    row, least = link, value
            rows[n, p] = row
            chosen = distance_m[n, row, p]
            part_distance_m[n, p] = chosen
            if chosen == chosen and (best_part < 0 or chosen < best_distance):
                best_part, best_distance = p, chosen
        column[n] = best_part
        all_present[n] = complete


__all__ = ["closest_parts"]

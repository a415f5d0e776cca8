"""The judge's protective separation per link x part pair, compiled (numba).

Every ground-truth sample asks, for each of the 8 x 17 link x part pairs, the protective
separation the pair needs and whether its distance is below it. As numpy calls these
cost some 20 us a sample, nearly all of it numpy's per-call cost; compiled, the same
operations in the same order give the same digits. ISO 13855's rule itself stays
:func:`hri_env.standard.ssm.iso13855_separation_m`, whose result comes in; the parts'
closest distances and margins stay numpy's ``fmin`` reductions (whose choice between
+0.0 and -0.0 depends on the lane numpy's SIMD loop gives a column). :func:`binding`
finds the pair that binds (``Verdict.binding_pair``) in ``np.nanargmin``'s order.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from hri_env.type_aliases import BoolArray, FloatArray


@numba.njit(cache=True, nogil=True)
def separation(
    distance_m: FloatArray,
    rest_m: FloatArray,
    standard_m: FloatArray,
    stop_time_s: float,
    human_speed_mps: FloatArray,
    required_m: FloatArray,
    ssm_fails: BoolArray,
) -> bool:
    """Each pair's protective separation and SSM verdict.

    Args:
        distance_m: (L, P) pair distances (NaN: the part is absent).
        rest_m: (L,) each link's terms besides the human's: its travel plus C, Z_d, Z_r.
        standard_m: (L,) ISO 13855's separation over the stop time with ``rest_m``.
        stop_time_s: Time until the robot is at rest.
        human_speed_mps: (P,) measured part speeds (NaN: unknown), or (0,) for none.
        required_m: (L, P) out: the protective separation, the standard's or the part's
            measured speed times the stop time plus the rest, where that is larger
            (``np.fmax``: an unknown speed keeps the standard's).
        ssm_fails: (L, P) out: the distance is below it (False where NaN).

    Returns:
        Whether SSM fails for any pair.
    """
    links, parts = distance_m.shape
    measured = len(human_speed_mps) > 0
    any_fail = False
    for link in range(links):
        for part in range(parts):
            required = standard_m[link]
            if measured:
                required = np.fmax(required, human_speed_mps[part] * stop_time_s + rest_m[link])
            required_m[link, part] = required
            fails = distance_m[link, part] < required
            ssm_fails[link, part] = fails
            any_fail = any_fail or fails
    return any_fail


@numba.njit(cache=True, nogil=True)
def binding(
    distance_m: FloatArray, required_m: FloatArray, violating_pairs: BoolArray, violated: bool
) -> int:
    """The flat (link, part) index of the pair with the smallest margin d - S.

    Among the violating pairs when ``violated``, else among all, in ``np.nanargmin``'s
    order (a NaN margin counts as +inf, the first of equal margins wins).

    Returns:
        The index into the (L, P) arrays; -1 when not ``violated`` and every margin is
        NaN (no part present).
    """
    links, parts = distance_m.shape
    best, best_margin, present = -1, math.inf, False
    for link in range(links):
        for part in range(parts):
            margin = distance_m[link, part] - required_m[link, part]
            if violated and not violating_pairs[link, part]:
                margin = math.inf
            if margin != margin:
                margin = math.inf
            else:
                present = True
            if best < 0 or margin < best_margin:
                best, best_margin = link * parts + part, margin
    return best if violated or present else -1


__all__ = ["binding", "separation"]

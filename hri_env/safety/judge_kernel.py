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
    stop_time_s: FloatArray,
    human_speed_mps: FloatArray,
    measured: BoolArray,
    required_m: FloatArray,
    ssm_fails: BoolArray,
    any_fail: BoolArray,
) -> None:
    """Each pair's protective separation and SSM verdict, for S samples.

    Args:
        distance_m: (S, L, P) pair distances (NaN: the part is absent).
        rest_m: (S, L) each link's terms besides the human's: its travel plus C, Z_d, Z_r.
        standard_m: (S, L) ISO 13855's separation over the stop time with ``rest_m``.
        stop_time_s: (S,) time until the robot is at rest.
        human_speed_mps: (S, P) measured part speeds (NaN: unknown).
        measured: (S,) whether the sample has measured part speeds at all.
        required_m: (S, L, P) out: the protective separation, the standard's or (where
            measured) the part's speed times the stop time plus the rest, where that is
            larger (``np.fmax``: an unknown speed keeps the standard's).
        ssm_fails: (S, L, P) out: the distance is below it (False where NaN).
        any_fail: (S,) out: whether SSM fails for any pair of the sample.
    """
    samples, links, parts = distance_m.shape
    for sample in range(samples):
        stop_s, fails_somewhere = stop_time_s[sample], False
        for link in range(links):
            for part in range(parts):
                required = standard_m[sample, link]
                if measured[sample]:
                    required = np.fmax(
                        required, human_speed_mps[sample, part] * stop_s + rest_m[sample, link]
                    )
                required_m[sample, link, part] = required
                fails = distance_m[sample, link, part] < required
                ssm_fails[sample, link, part] = fails
                fails_somewhere = fails_somewhere or fails
        any_fail[sample] = fails_somewhere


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

"""The second-order back-off's trust-region subproblem, compiled (numba; importing this module
needs numba).

:func:`ball_bisection` is the bisection of :func:`sqp_robust.solver.backoff.ball_minimum` —
the dual of min over ‖s‖₂ ≤ 1 of g·s + ½ sᵀHs, maximised over μ by bisection on its slope
½(Σ g̃ᵢ²/(λᵢ + μ)² − 1) — one problem at a time: the same arithmetic in the same order (the
sum over i left to right, as NumPy sums a short last axis), the same fixed number of steps,
so the same μ and minimum; ``tests/solver/test_tube_check.py`` checks both agree.  In NumPy
every step is a handful of temporaries over the whole batch (61 slopes per call, the wide
hopper's back-off: 8 % of its contact-robust solve, profiled).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, error_model="numpy")
def _maximum(a, b):
    """np.maximum of two floats: NaN if either is."""
    if a != a or b != b:
        return np.nan
    return a if a > b else b


@numba.njit(cache=True, error_model="numpy")
def _slope(lam, gt2, mu):
    """Σ g̃ᵢ²/max(λᵢ + μ, 1e-300)² − 1 over the terms with g̃ᵢ² > 0."""
    acc = 0.0
    for i in range(lam.size):
        if gt2[i] > 0.0:
            d = _maximum(lam[i] + mu, 1e-300)
            acc += gt2[i] / d ** 2
    return acc - 1.0


@numba.njit(cache=True, error_model="numpy")
def ball_bisection(lam, gt2, iterations):
    """min of the dual per row b of ``lam``/``gt2`` (P, n): the eigenvalues λ (ascending) of
    H and g̃² = (Qᵀg)²; (P,) minima −½ Σ g̃ᵢ²/(λᵢ + μ) − ½μ."""
    P, n = lam.shape
    out = np.empty(P)
    for b in range(P):
        lo0 = _maximum(0.0, -lam[b, 0])
        norm2 = 0.0
        for i in range(n):
            norm2 += gt2[b, i]
        lo, hi = lo0, lo0 + np.sqrt(norm2) + 1.0
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            if _slope(lam[b], gt2[b], mid) > 0.0:
                lo = mid
            else:
                hi = mid
        mu = lo0 if _slope(lam[b], gt2[b], lo0) <= 0.0 else hi
        acc = 0.0
        for i in range(n):
            if gt2[b, i] > 0.0:
                acc += gt2[b, i] / _maximum(lam[b, i] + mu, 1e-300)
        out[b] = -0.5 * acc - 0.5 * mu
    return out

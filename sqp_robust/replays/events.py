"""Locating events on a step, vectorised over rows: Illinois regula falsi on brackets, golden-
section refinement of near-zero minima, the first crossing on a step's dense output."""

from __future__ import annotations

from typing import Callable

import numpy as np

ROOT_TOLERANCE = 1e-13      # s: bracket width at which an event time is accepted


ROOT_ITERATIONS = 100


GOLDEN_ITERATIONS = 32      # golden-section shrink 0.618^32 ≈ 2e-7 of a monitor spacing


TIE_TOLERANCE = 1e-10       # s: constraint crossings closer than this are one instant


def after_switch(theta, theta_end, event, h):
    """Which constraint crossings at step fractions ``theta`` do not count as failures: those
    past the step's end ``theta_end``, and — on a step that ends at the guard's event
    (``event``) — those within ``TIE_TOLERANCE`` seconds of it.  A constraint that reaches
    zero at the sample's own switch (the liftoff guard F_z itself, or a friction cone that
    vanishes with it) is 0 there, not < 0: the crossing is the switch (its root is located
    on the same dense output to ``ROOT_TOLERANCE``, so only the side it is bracketed from
    differs), and after it the sample is in the next mode.  Arrays broadcast."""
    at_event = event & ((theta_end - theta) * h <= TIE_TOLERANCE)
    return (theta > theta_end) | at_event


def bracket_root(phi: Callable, lo, hi, f_lo, f_hi, crossed: Callable, tol) -> tuple:
    """Vectorised Illinois (regula falsi) on brackets [lo, hi] of step fractions.

    Invariant: ``crossed(f_hi)`` and not ``crossed(f_lo)``; ``phi(sel, theta)`` evaluates the
    event function of the brackets ``sel`` at ``theta``.  Iterates until hi − lo ≤ tol (per
    bracket).  Each secant point is kept at least tol/2 inside the bracket, so that once it
    lands on the root the next one closes the bracket from the other side; a non-finite one
    is replaced by the midpoint.  Returns (lo, hi).
    """
    lo, hi, f_lo, f_hi = (np.array(a, dtype=float) for a in (lo, hi, f_lo, f_hi))
    last = np.zeros(lo.shape, dtype=np.int8)          # +1: hi moved last, −1: lo moved last
    active = np.nonzero(hi - lo > tol)[0]
    for _ in range(ROOT_ITERATIONS):
        if not active.size:
            break
        a = active
        width = hi[a] - lo[a]
        theta = lo[a] + width * f_lo[a] / (f_lo[a] - f_hi[a])
        theta = np.where(np.isfinite(theta), theta, lo[a] + 0.5 * width)
        theta = np.clip(theta, lo[a] + 0.5 * tol[a], hi[a] - 0.5 * tol[a])
        f = phi(a, theta)
        c = crossed(f)
        up, down = a[c], a[~c]
        f_lo[up[last[up] == 1]] *= 0.5
        hi[up], f_hi[up], last[up] = theta[c], f[c], 1
        f_hi[down[last[down] == -1]] *= 0.5
        lo[down], f_lo[down], last[down] = theta[~c], f[~c], -1
        active = a[hi[a] - lo[a] > tol[a]]
    return lo, hi


def first_crossing(values, thetas, start, crossed: Callable, evaluate: Callable, tol
                    ) -> np.ndarray:
    """First θ ≥ θ_start in [0, 1] where a function crosses (``crossed``), per row; inf if none.

    ``values`` (r, m) are the function at the monitor points ``thetas`` (m,); ``evaluate(rows,
    θ)`` evaluates it on the dense output.  A sampled crossing is bracketed and located; each
    near-zero local minimum of the samples before it is refined (golden section) and, if it
    crosses, its crossing located; the earliest wins (module docstring).
    """
    r, m = values.shape
    q = np.arange(m)
    eligible = q[None] >= start[:, None]
    hit = crossed(values) & eligible
    has = hit.any(axis=1)
    first = np.argmax(hit, axis=1)
    out = np.full(r, np.inf)
    now = np.nonzero(has & (first == start))[0]
    out[now] = thetas[first[now]]
    inner = np.nonzero(has & (first > start))[0]
    if inner.size:
        k = first[inner]
        _, out[inner] = bracket_root(lambda sel, th: evaluate(inner[sel], th), thetas[k - 1],
                                      thetas[k], values[inner, k - 1], values[inner, k], crossed,
                                      tol[inner])
    inf = np.full((r, 1), np.inf)
    left = np.where(q[None] > start[:, None], np.hstack([inf, values[:, :-1]]), np.inf)
    right = np.hstack([values[:, 1:], inf])
    spread = np.maximum(np.where(np.isfinite(left), np.abs(left - values), 0.0),
                        np.where(np.isfinite(right), np.abs(right - values), 0.0))
    before = q[None] < np.where(has, first, m)[:, None]     # dips before a sampled crossing
    candidate = before & eligible & (values <= left) & (values <= right) & (values - spread <= 0)
    rows, k = np.nonzero(candidate)
    if rows.size:
        a, b = thetas[np.maximum(k - 1, start[rows])], thetas[np.minimum(k + 1, m - 1)]
        theta_min, f_min = golden_min(lambda sel, th: evaluate(rows[sel], th), a, b)
        dip = np.nonzero(crossed(f_min))[0]
        if dip.size:
            d = rows[dip]
            f_a = evaluate(d, a[dip])
            _, th = bracket_root(lambda sel, th: evaluate(d[sel], th), a[dip], theta_min[dip],
                                  f_a, f_min[dip], crossed, tol[d])
            np.minimum.at(out, d, th)
    return out


def golden_min(f: Callable, a, b) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised golden-section search for the minimum of f(sel, θ) on [a, b] per row."""
    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = np.array(a, dtype=float), np.array(b, dtype=float)
    everyone = np.arange(a.size)
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = f(everyone, c), f(everyone, d)
    for _ in range(GOLDEN_ITERATIONS):
        left = fc < fd
        b, a = np.where(left, d, b), np.where(left, a, c)
        new = np.where(left, b - ratio * (b - a), a + ratio * (b - a))
        f_new = f(everyone, new)
        c, d, fc, fd = (np.where(left, new, d), np.where(left, c, new),
                        np.where(left, f_new, fd), np.where(left, fc, f_new))
    best = fc < fd
    return np.where(best, c, d), np.where(best, fc, fd)

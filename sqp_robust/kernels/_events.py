"""The compiled replay's evaluations on a step's dense output (numba, one sample at a time):
the guard or a checked constraint at a step fraction, the located first crossing (Illinois
regula falsi, the golden-section dip search: the rules of
:mod:`sqp_robust.replays.events`) and the running minima of the checked constraints
(:mod:`sqp_robust.replays.margins`).  Used by :func:`sqp_robust.kernels._replay.
replay_mode`; importing this module needs numba."""

from __future__ import annotations

import numba
import numpy as np

from sqp_robust.kernels._point import call_point, contact_forces

GUARD, CHECK = 0, 1                     # which function an event search evaluates

_JIT = dict(cache=True, error_model="numpy")


@numba.njit(inline="always", **_JIT)
def _dense_state(x0, Qd, theta, out):
    """out = x0 + Qd (θ, θ², θ³, θ⁴) (dopri5.dense_state)."""
    theta2 = theta * theta
    p1, p2, p3, p4 = theta, theta2, theta2 * theta, theta2 * theta2
    for a in range(x0.size):
        out[a] = x0[a] + (Qd[a, 0] * p1 + Qd[a, 1] * p2 + Qd[a, 2] * p3 + Qd[a, 3] * p4)


@numba.njit(inline="always", **_JIT)
def _fill_y(y, x, u, p, t):
    n_x, n_u, n_p = x.size, u.size, p.size
    for a in range(n_x):
        y[a] = x[a]
    for a in range(n_u):
        y[n_x + a] = u[a]
    for a in range(n_p):
        y[n_x + n_u + a] = p[a]
    y[n_x + n_u + n_p] = t


@numba.njit(inline="always", **_JIT)
def _evaluate(fns, c_fn, g_fn, n_q, n_l, which, y, cvals, work):
    """The guard (which = GUARD, into cvals[0]) or every constraint (into cvals) at y; y has
    n_λ spare entries at its end, where the contact forces go for the constraints."""
    if which == GUARD:
        call_point(g_fn, y, cvals, 0)
        return
    if n_l > 0:
        contact_forces(fns, n_q, n_l, y, work)
        n_y = y.size - n_l
        for a in range(n_l):
            y[n_y + a] = work[n_q + a]
    call_point(c_fn, y, cvals, 0)


@numba.njit(inline="always", **_JIT)
def _crossed(which, v):
    return v <= 0.0 if which == GUARD else v < 0.0


@numba.njit(inline="always", **_JIT)
def _is_dip(values, q, start):
    """Sample q is a discrete local minimum within one neighbouring variation of zero."""
    m = values.size
    v = values[q]
    left = values[q - 1] if q > start else np.inf
    right = values[q + 1] if q < m - 1 else np.inf
    spread = 0.0
    if np.isfinite(left):
        spread = abs(left - v)
    if np.isfinite(right):
        spread = max(spread, abs(right - v))
    return v <= left and v <= right and v - spread <= 0.0


@numba.njit(inline="always", **_JIT)
def _scan(which, values, start):
    """(first sampled crossing at or after ``start``, or m; a dip before it to refine?)"""
    m = values.size
    first = m
    for q in range(start, m):
        if _crossed(which, values[q]):
            first = q
            break
    for q in range(start, first):
        if _is_dip(values, q, start):
            return first, True
    return first, False


@numba.njit(inline="always", **_JIT)
def _value_at(fns, c_fn, g_fn, n_q, n_l, which, col, dense, bufs, theta):
    """The guard or checked constraint column ``col`` on the dense output at step fraction θ:
    ``dense`` = (x0, Qd, u, p, t0, h), the step's dense output, input, parameters, start and
    length; ``bufs`` = (x, y (n_y + n_λ), constraint values, KKT work)."""
    x0, Qd, u, p, t0, h = dense
    x, y, cvals, work = bufs
    _dense_state(x0, Qd, theta, x)
    _fill_y(y, x, u, p, t0 + theta * h)
    _evaluate(fns, c_fn, g_fn, n_q, n_l, which, y, cvals, work)
    return cvals[0] if which == GUARD else cvals[col]


@numba.njit(**_JIT)
def _value(fns, c_fn, g_fn, n_q, n_l, which, col, dense, bufs, theta):
    """:func:`_value_at`, not inlined (the rare searches call it many times)."""
    return _value_at(fns, c_fn, g_fn, n_q, n_l, which, col, dense, bufs, theta)


@numba.njit(inline="always", **_JIT)
def _bracket_root(fns, c_fn, g_fn, n_q, n_l, which, col, dense, bufs, lo, hi, f_lo, f_hi,
                  tol, iterations):
    """Illinois regula falsi on [lo, hi] (replays.events.bracket_root, one bracket): returns hi."""
    last = 0
    if not hi - lo > tol:
        return hi
    for _ in range(iterations):
        width = hi - lo
        theta = lo + width * f_lo / (f_lo - f_hi)
        if not np.isfinite(theta):
            theta = lo + 0.5 * width
        theta = min(max(theta, lo + 0.5 * tol), hi - 0.5 * tol)
        f = _value(fns, c_fn, g_fn, n_q, n_l, which, col, dense, bufs, theta)
        if _crossed(which, f):
            if last == 1:
                f_lo *= 0.5
            hi, f_hi, last = theta, f, 1
        else:
            if last == -1:
                f_hi *= 0.5
            lo, f_lo, last = theta, f, -1
        if not hi - lo > tol:
            break
    return hi


@numba.njit(**_JIT)
def _golden_min(fns, c_fn, g_fn, n_q, n_l, which, col, dense, bufs, a, b, iterations):
    """Golden-section search for the minimum of the guard or constraint ``col`` on [a, b] of
    the step (replays.events.golden_min, one row): (θ, value)."""
    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc = _value(fns, c_fn, g_fn, n_q, n_l, which, col, dense, bufs, c)
    fd = _value(fns, c_fn, g_fn, n_q, n_l, which, col, dense, bufs, d)
    for _ in range(iterations):
        if fc < fd:
            b = d
            new = b - ratio * (b - a)
            f_new = _value(fns, c_fn, g_fn, n_q, n_l, which, col, dense, bufs, new)
            c, d, fc, fd = new, c, f_new, fc
        else:
            a = c
            new = a + ratio * (b - a)
            f_new = _value(fns, c_fn, g_fn, n_q, n_l, which, col, dense, bufs, new)
            c, d, fc, fd = d, new, fd, f_new
    return (c, fc) if fc < fd else (d, fd)


@numba.njit(**_JIT)
def _track_margins(fns, c_fn, g_fn, n_q, n_l, V, thetas, theta_end, event, check_cols,
                   dense, bufs, golden_iterations, s, margins, tie_tolerance):
    """Lower the running minimum of every checked constraint of sample s by this step's
    (replays.accurate.track_margins, one row): the smallest monitor value on [0, θ_end]; an
    interior discrete minimum below the running one refined by golden section over its two
    neighbouring sub-intervals; at a guard event the value at θ_end too — 0 if it is < 0 but
    was ≥ 0 ``tie_tolerance`` s before (zero at the switch: replays.margins.at_the_switch);
    a guard event at the step's start (an input jump fired it) gives 0 for a value < 0 there
    and nothing else of the step (the sample switches at once: replays.margins)."""
    margin_value, margin_time, slots = margins
    t0, h = dense[4], dense[5]
    m = thetas.size
    at_once = event and theta_end <= 0.0
    for c in range(check_cols.size):
        slot = slots[c]
        best, q_best = np.inf, 0
        for q in range(m):
            if thetas[q] > theta_end or at_once:
                break
            if V[1 + c, q] < best:
                best, q_best = V[1 + c, q], q
        theta_best = thetas[q_best]
        if (0 < q_best < m - 1 and thetas[q_best + 1] <= theta_end
                and best < margin_value[s, slot]):
            th, f = _golden_min(fns, c_fn, g_fn, n_q, n_l, CHECK, check_cols[c], dense, bufs,
                                thetas[q_best - 1], thetas[q_best + 1], golden_iterations)
            if f < best:
                best, theta_best = f, th
        if event:
            f = _value(fns, c_fn, g_fn, n_q, n_l, CHECK, check_cols[c], dense, bufs, theta_end)
            if f < 0.0:
                back = max(theta_end - tie_tolerance / max(h, 1e-300), 0.0)
                if at_once or _value(fns, c_fn, g_fn, n_q, n_l, CHECK, check_cols[c], dense,
                                     bufs, back) >= 0.0:
                    f = 0.0
            if f < best:
                best, theta_best = f, theta_end
        if best < margin_value[s, slot]:
            margin_value[s, slot] = best
            margin_time[s, slot] = t0 + theta_best * h


@numba.njit(**_JIT)
def _first_crossing(fns, c_fn, g_fn, n_q, n_l, which, col, values, thetas, start, dense,
                    bufs, tol, search):
    """First θ ≥ θ_start where the function crosses, inf if none (replays.events.first_crossing
    for one row): the sampled crossing located, every near-zero local minimum before it
    refined by golden section (replays.events.golden_min) and, if it crosses, its crossing
    located; the earliest wins."""
    root_iterations, golden_iterations = search
    m = values.size
    first, _ = _scan(which, values, start)
    out = np.inf
    if first < m:
        if first == start:
            out = thetas[first]
        else:
            out = _bracket_root(fns, c_fn, g_fn, n_q, n_l, which, col, dense, bufs,
                                thetas[first - 1], thetas[first], values[first - 1],
                                values[first], tol, root_iterations)
    for q in range(start, first):
        if not _is_dip(values, q, start):
            continue
        a0, b0 = thetas[max(q - 1, start)], thetas[min(q + 1, m - 1)]
        theta_min, f_min = _golden_min(fns, c_fn, g_fn, n_q, n_l, which, col, dense, bufs,
                                       a0, b0, golden_iterations)
        if _crossed(which, f_min):
            f_a = _value(fns, c_fn, g_fn, n_q, n_l, which, col, dense, bufs, a0)
            out = min(out, _bracket_root(fns, c_fn, g_fn, n_q, n_l, which, col, dense, bufs,
                                         a0, theta_min, f_a, f_min, tol, root_iterations))
    return out

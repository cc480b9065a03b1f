"""Margins of a replay (``replay(…, margins=True)``; for :mod:`sqp_robust.analysis.verify`).

Per sample and checked constraint (``ReplayPlan.checks`` order): the constraint's running
minimum over the replay while the sample is in that mode, lowered on every accepted step of
the accurate replay by the step's smallest monitor value on [0, θ_end] — an interior discrete
minimum below the running one refined by golden section over its two neighbouring
sub-intervals, the value at a guard event included (0 for a constraint that reaches zero at
that switch, as the failure rule has it: :func:`at_the_switch`; a guard fired at once by an
input jump, at the step's start, is such a switch: a value < 0 there counts 0, as the replay
does not count it a failure) (:func:`track_margins`; the
compiled loop does the same in ``sqp_robust.kernels._events._track_margins``).  Failed samples are followed to the end,
so a failure is a negative margin.  The **contact margin** (:func:`contact_margins`) is the
time left in the horizon after the last planned contact, negative for a missed one.  Not
tracked, margins cost the step loop one test per step.
"""

from __future__ import annotations

import numpy as np

from sqp_robust.replays.events import TIE_TOLERANCE, golden_min


def track_margins(op, st, s, X, T, thetas, state_at, theta_end, event, h) -> None:
    """Lower ``st.margin_value`` / ``st.margin_time`` of samples s (one mode, one accepted
    step each: dense states X (n, m, n_x) at times T on the fractions ``thetas``, the guard's
    event at ``theta_end`` where ``event``) by that step's minima (module docstring)."""
    u, p, t0 = st.u[s], st.p[s], st.t[s]
    m = thetas.size
    C = op.checks(X, u[:, None], p[:, None], T)                            # (n, m, n_c)
    at_once = np.asarray(event, dtype=bool) & (theta_end <= 0.0)    # an input jump fired it
    C = np.where(((thetas[None] <= theta_end[:, None]) & ~at_once[:, None])[..., None], C,
                 np.inf)
    q = np.argmin(C, axis=1)                                                # (n, n_c)
    best = np.take_along_axis(C, q[:, None], axis=1)[:, 0]
    at = thetas[q]
    current = st.margin_value[s][:, op.check_slots]
    refine = (q > 0) & (q < m - 1) & (best < current) & \
        (thetas[np.minimum(q + 1, m - 1)] <= theta_end[:, None])
    rows, cols = np.nonzero(refine)

    def check_at(sel, theta):
        r, c = rows[sel], cols[sel]
        values = op.checks(state_at(r, theta), u[r], p[r], t0[r] + theta * h[r])
        return values[np.arange(r.size), c]

    if rows.size:
        theta, f = golden_min(check_at, thetas[q[rows, cols] - 1], thetas[q[rows, cols] + 1])
        lower = f < best[rows, cols]
        best[rows[lower], cols[lower]], at[rows[lower], cols[lower]] = f[lower], theta[lower]
    ev = np.nonzero(event)[0]
    if ev.size:
        f = op.checks(state_at(ev, theta_end[ev]), u[ev], p[ev], t0[ev] + theta_end[ev] * h[ev])
        f = at_the_switch(op, state_at, u[ev], p[ev], t0[ev], h[ev], theta_end[ev], ev, f)
        f = np.where(at_once[ev][:, None] & (f < 0), 0.0, f)
        lower = f < best[ev]
        best[ev] = np.where(lower, f, best[ev])
        at[ev] = np.where(lower, theta_end[ev][:, None], at[ev])
    r, c = np.nonzero(best < current)
    st.margin_value[s[r], op.check_slots[c]] = best[r, c]
    st.margin_time[s[r], op.check_slots[c]] = t0[r] + at[r, c] * h[r]


def at_the_switch(op, state_at, u, p, t0, h, theta_end, rows, f):
    """The constraint values ``f`` (n, n_c) at the guard's event, with a value < 0 that was
    still ≥ 0 ``TIE_TOLERANCE`` s before the event counted as 0: that constraint reaches zero
    at the sample's own switch (the guard itself, or one vanishing with it), which the replay
    counts as the switch, not a failure (:func:`sqp_robust.replays.events.after_switch`)."""
    below = f < 0
    if not below.any():
        return f
    back = np.maximum(theta_end - TIE_TOLERANCE / np.maximum(h, 1e-300), 0.0)
    before = op.checks(state_at(rows, back), u, p, t0 + back * h)
    return np.where(below & (before >= 0), 0.0, f)


def contact_margins(ops, plan, st) -> np.ndarray:
    """Time left after the last planned contact, T_end − τ_last (s), per sample; a sample
    still short of its last planned mode at T_end gets −g/(−ġ) of the guard it is waiting for
    (the time its contact would still need at the present rate, negative; −inf when the
    guard is not decreasing), so that the margin passes through 0 where a contact moves past
    the horizon end."""
    B, M, end = len(st.mode), plan.n_modes, plan.mode_starts[-1]
    out = np.full(B, np.inf) if M == 1 else end - st.switch_times[:, -1]
    for i, op in enumerate(ops[:-1]):
        s = np.nonzero(st.mode == i)[0]
        if not s.size:
            continue
        x, p = st.x[s], st.p[s]
        u = plan.applied_inputs(i, np.full(s.size, end), x)
        y = op.model.stack(x, u, p, np.full(s.size, end))
        ev = op.transition.guard(y, 1)
        rate = np.einsum("na,na->n", ev.jac[:, op.model.x_slice], op.field(x, u, p, end)) \
            + ev.jac[:, -1]
        out[s] = np.where(rate < 0, -ev.value / np.where(rate < 0, -rate, 1.0), -np.inf)
    return out

"""Initial guesses from the model: when does each planned contact happen under a given input?

A problem file names its initial guess (PROBLEMS.md).  For a landing, a good guess puts every
planned switch where the guard is reached under zero input: :func:`touchdown_times` integrates
each planned mode from x₀ until the guard of its transition crosses zero, applies the reset,
and goes on; δt_m = (t_m − t_{m−1}) / N_m then ends mode m on its guard.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from sqp_robust.compiled.model import CompiledModel


def touchdown_times(model: CompiledModel, modes: Sequence[str], x0, p,
                    u: Optional[np.ndarray] = None, horizon: float = 1.0) -> tuple[float, ...]:
    """The times of the planned switches ``modes[0] → modes[1] → …`` under the constant input
    ``u`` (default zero) from ``x0`` at parameters ``p``: each guard located as an event
    (DOP853, rtol = atol = 1e-12; the crossing from above), the reset applied at it.

    Raises :class:`RuntimeError` naming the switch that does not happen within ``horizon`` s
    of the previous one.
    """
    from scipy.integrate import solve_ivp

    p = np.asarray(p, dtype=float)
    u = np.zeros(model.n_u) if u is None else np.asarray(u, dtype=float)
    x, t = np.asarray(x0, dtype=float).copy(), 0.0
    times = []
    for source, target in zip(modes[:-1], modes[1:]):
        mode, tr = model.mode(source), model.transition(source, target)

        def rhs(s, xs, mode=mode):
            return mode.dynamics(model.stack(xs, u, p, s))[0].value

        def guard(s, xs, tr=tr):
            return float(tr.guard(model.stack(xs, u, p, s)).value)

        guard.terminal, guard.direction = True, -1
        sol = solve_ivp(rhs, (t, t + horizon), x, method="DOP853", events=guard,
                        rtol=1e-12, atol=1e-12)
        if not sol.t_events[0].size:
            raise RuntimeError(f"no {source} -> {target} switch within {horizon:g} s")
        t = float(sol.t_events[0][0])
        x = tr.reset(model.stack(sol.y_events[0][0], u, p, t)).value
        times.append(t)
    return tuple(times)

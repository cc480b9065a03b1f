"""Replaying a plan on the true hybrid system under many parameter samples at once.

:func:`~sqp_robust.replays.engine.replay` is the entry point (its docstring states the rules:
input schedule, guard arming, failure classification).  :mod:`.plan` (what is replayed),
:mod:`.options` (which integrator), :mod:`.outcome` (what comes back); the integrators:
:mod:`.accurate` (error-controlled DOPRI5, NumPy reference), :mod:`.compiled_loop` (the same
loop per sample in compiled code, :func:`sqp_robust.kernels.replay_loop`),
:mod:`.grid` (the plan's own RK4 grid, for diagnosis); shared by them :mod:`.ops` (one mode,
batched), :mod:`.events` (root finding on a step), :mod:`.margins` (each checked constraint's
minimum over the replay, ``margins=True``) and :mod:`.dopri5` (the tableau and dense
output).
"""

from sqp_robust.common.lazy import lazy_exports

_NAMES = {
    ".engine": ("replay",),
    ".plan": ("ReplayPlan",),
    ".options": ("IntegratorOptions", "INTEGRATORS"),
    ".outcome": ("Replay", "ModeRecord", "NUMERICAL_FAILURE"),
}
__all__ = [n for names in _NAMES.values() for n in names]
__getattr__, __dir__ = lazy_exports(__name__, {n: m for m, names in _NAMES.items() for n in names})

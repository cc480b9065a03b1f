"""What a replay returns: per sample its first failure (label, time, mode, constraint, value)
and switch times, and the states and checked constraints at the plan's sub-step points."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from sqp_robust.replays.ops import ModeOps
from sqp_robust.replays.options import IntegratorOptions
from sqp_robust.replays.plan import ReplayPlan

NUMERICAL_FAILURE = "numerical"


RECORD_BLOCK = 256          # samples per block of the recorded constraint values


@dataclass
class Outcome:
    """Per-sample outcome of a replay in progress (internal): first failure and switch times."""

    failure: np.ndarray               # (B,) object: label or None
    failure_time: np.ndarray          # (B,)
    failure_mode: np.ndarray          # (B,) planned-mode index at the failure, −1 if none
    failure_constraint: np.ndarray    # (B,) object: constraint name or None
    failure_value: np.ndarray         # (B,) its value at the failure instant
    switch_times: np.ndarray          # (B, M − 1)
    # switch j → (B, n_c): its transition's constraints at each sample's impact (NaN: none),
    # recorded when the plan checks impacts (ReplayPlan.impacts)
    impact_values: Optional[dict] = None

    @classmethod
    def empty(cls, B: int, M: int) -> dict:
        return dict(failure=np.full(B, None, dtype=object), failure_time=np.full(B, np.nan),
                    failure_mode=np.full(B, -1), failure_constraint=np.full(B, None, dtype=object),
                    failure_value=np.full(B, np.nan), switch_times=np.full((B, M - 1), np.nan))

    def fail(self, samples, labels, times, modes, constraints=None, values=np.nan) -> None:
        """Record a failure for those of ``samples`` that have not failed yet."""
        samples = np.asarray(samples, dtype=int)
        if not samples.size:            # the common case of a step: nothing failed
            return
        new = self.failure[samples] == None  # noqa: E711 (element-wise on an object array)
        shape = samples.shape
        labels = np.broadcast_to(np.asarray(labels, dtype=object), shape)
        names = np.broadcast_to(np.asarray(constraints, dtype=object), shape)
        self.failure[samples[new]] = labels[new]
        self.failure_time[samples[new]] = np.broadcast_to(times, shape)[new]
        self.failure_mode[samples[new]] = np.broadcast_to(modes, shape)[new]
        self.failure_constraint[samples[new]] = names[new]
        self.failure_value[samples[new]] = np.broadcast_to(values, shape)[new]

    @property
    def alive(self) -> np.ndarray:
        return self.failure == None  # noqa: E711


@dataclass(frozen=True, eq=False)
class ModeRecord:
    """A planned mode's sub-step points (interval k, sub-step s = 0…S) in the replay.

    ``x`` (B, N, S+1, n_x) is the replayed state at the planned point times ``t`` (N, S+1);
    ``constraints`` (B, N, S+1, n_c) the checked constraints of this mode there, each with its
    interval's input; both are meaningful only where ``in_mode`` (B, N, S+1) is true, i.e.
    where the sample is actually in this mode at that time.
    """

    name: str
    dt: float
    t: np.ndarray
    x: np.ndarray
    constraint_names: tuple[str, ...]
    constraints: np.ndarray
    in_mode: np.ndarray


@dataclass(frozen=True, eq=False)
class Replay:
    """Outcome of :func:`replay` for B samples.

    ``failure`` (B,) object: the label of each sample's first failure, or None;
    ``failure_time`` (B,) NaN if none; ``switch_times`` (B, M − 1) time of the switch out of
    planned mode i, NaN if it never happened; ``final_mode`` (B,) index into the planned
    sequence; ``final_x`` (B, n_x) at the end of the horizon; ``modes``: one
    :class:`ModeRecord` per planned mode (empty without ``record``).

    With ``margins`` (:func:`replay`; :mod:`sqp_robust.replays.margins`): ``margins`` (B, C)
    the smallest value of each checked constraint (``plan.checks`` order) over the sample's
    replay while it is in that mode, ``margin_times`` where it is (+inf and NaN if the sample
    never was in the mode), and ``contact_margin`` (B,) the time left in the horizon after the
    last planned contact, T_end − τ_last, negative for a missed contact.  A sample that fails
    a check has that check's margin < 0; one that misses its contact has ``contact_margin``
    < 0.
    """

    plan: ReplayPlan
    p: np.ndarray
    failure: np.ndarray
    failure_time: np.ndarray
    switch_times: np.ndarray
    final_mode: np.ndarray
    final_x: np.ndarray
    modes: tuple[ModeRecord, ...] = field(default=())
    failure_mode: Optional[np.ndarray] = None         # (B,) planned-mode index, −1 if none
    failure_constraint: Optional[np.ndarray] = None   # (B,) object: constraint name or None
    failure_value: Optional[np.ndarray] = None        # (B,) its value at the failure instant
    options: IntegratorOptions = IntegratorOptions.rk4_grid()
    midpoints: tuple[ModeRecord, ...] = ()            # at sub-step midpoints (``midpoints``)
    margins: Optional[np.ndarray] = None              # (B, len(plan.checks)) (``margins``)
    margin_times: Optional[np.ndarray] = None         # (B, len(plan.checks)) where they are
    contact_margin: Optional[np.ndarray] = None       # (B,) s (``margins``)
    # switch j → (B, n_c): its transition's constraints at each sample's impact (NaN where it
    # did not switch), when the plan checks impacts (ReplayPlan.impacts)
    impact_values: Optional[dict] = None

    @property
    def failed(self) -> np.ndarray:
        return self.failure != None  # noqa: E711

    @property
    def samples(self) -> int:
        return len(self.p)


@dataclass(frozen=True, eq=False)
class History:
    """States (points, B, n_x) and actual modes (points, B) at the recording ``grid``."""

    grid: np.ndarray
    x: np.ndarray
    mode: np.ndarray

    @classmethod
    def empty(cls, grid: np.ndarray, B: int, n_x: int) -> "History":
        points = len(grid)
        return cls(grid, np.full((points, B, n_x), np.nan), np.full((points, B), -1, dtype=int))


def record_mode(op: ModeOps, plan: ReplayPlan, i: int, hist: History, P, index) -> ModeRecord:
    """States and checked constraints of planned mode i at the recorded points ``index``
    (N, K) of ``hist`` — its sub-step points (K = S + 1) or midpoints (K = S) — per sample."""
    x = np.moveaxis(hist.x[index], 2, 0)                          # (B, N, K, n_x)
    u = np.broadcast_to(plan.inputs[i][:, None, :], index.shape + plan.inputs[i].shape[1:])[None]
    if plan.closed_loop:
        # the input held over sub-step s was sampled at point s; the interval's end point
        # carries the input of its last sub-step (as in the plan's tubes)
        held = np.minimum(np.arange(plan.substeps + 1), plan.substeps - 1)
        x_held = x[:, :, held]
        ref = plan.reference[i][:, held]
        K = plan.gains[i][:, held]
        u = u + np.einsum("kspa,bksa->bksp", K, ref[None] - x_held)
    t = hist.grid[index]
    # in blocks of samples: the stacked arguments of a whole chunk would not stay in cache
    c = np.empty(x.shape[:-1] + (op.check_index.size,))
    for lo in range(0, x.shape[0], RECORD_BLOCK):
        hi = lo + RECORD_BLOCK
        c[lo:hi] = op.checks(x[lo:hi], u if u.shape[0] == 1 else u[lo:hi],
                             P[lo:hi, None, None, :], t[None])
    names = tuple(op.mode.constraint_names[k] for k in op.check_index)
    return ModeRecord(plan.modes[i], plan.dts[i], t, x, names, c,
                      np.moveaxis(hist.mode[index], 2, 0) == i)

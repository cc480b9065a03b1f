"""A 3-D plan's inputs replayed in MuJoCo at parameter samples, each sample labelled with
the replay's failure labels (issue 35, item 6; optional ``validate`` extra).

The robot is a :class:`~sqp_robust.analysis.mujoco_solo3d.MujocoRobot` (Solo-12 from its URDF)
with one ``contact`` sensor (found, force in the contact frame) and a ``framepos`` and
``framelinvel`` sensor per foot site added to its MJCF (:func:`sensor_mjcf`).  Each sample:
its parameters into the model (base mass, payload mass and position, ground height …), the
plan's initial state mapped to MuJoCo's coordinates, the plan's inputs open loop under the
project's input model (PROBLEMS.md "Open-loop replay": a function of absolute time *and of
the mode the system is actually in* — past the end of a mode's planned interval its last
input is held, a mode entered before its planned start uses its first input; the mode
switches when a foot the next planned mode adds first touches the floor in MuJoCo): one
``mujoco.rollout`` call per mode from the step of its touchdown to the horizon's end, cut at
the next touchdown (:func:`mode_step_inputs`; ``Replay3dSettings.schedule="time"``: the plan's interval that
holds the step's start whatever the mode, :func:`step_inputs`, one call); then the labels
from the recorded sensors (sample i of a sensor is MuJoCo's forward pass at the start of
step i, time i h), all in NumPy:

* a foot touching the floor before a foot planned to touch earlier has, or a foot the plan
  never puts down touching: ``unplanned_contact`` (at its first contact);
* ``impact_window`` after a foot's first contact (the compliant impact; not checked in it):
  the foot leaving the floor is ``{foot}_liftoff`` (with ``liftoff_duration``: only once it
  has had no contact for that long, :func:`~sqp_robust.analysis.mujoco_replay.liftoff_steps`
  steps in a row; a shorter loss of contact is a flicker); moving along the floor faster than
  ``slip_speed``, or (``force_ratio``) |F_t| > ratio · F_n, is ``{foot}_slip``, or
  ``impact_slip`` within the next ``impact_window``; with ``force_ratio``, the impulse over the
  impact window outside the ratio is ``impact_slip`` too; ``pyramid``: the ratio's
  inscribed pyramid of 4 facets instead of its cone (the project's ``friction_pyramid``:
  |F_x|, |F_y| ≤ ratio cos(π/4) F_n; MuJoCo's frame of a sphere on the plane floor has its
  tangents along world y and −x, so the facets are the contact frame's axes);
* a foot planned to touch down not down at the horizon's end: ``missed_touchdown``.

The first failure in time is the sample's label.  Plans with a planned liftoff are not
replayed (a landing's feet stay down).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from sqp_robust.analysis import mujoco_solo3d as ms
from sqp_robust.analysis.mujoco_replay import MujocoReplay, contact_gap_runs, liftoff_steps

SENSOR_WIDTH = 10           # per foot: found, force (3), position (3), velocity (3)


@dataclass(frozen=True)
class Replay3dSettings:
    """The contact (:class:`~sqp_robust.analysis.mujoco_solo3d.Contact3d`) and the labels'
    thresholds (module docstring)."""

    contact: ms.Contact3d = field(default_factory=ms.Contact3d)
    slip_speed: float = 0.02
    impact_window: float = 2e-3
    force_ratio: Optional[float] = None
    pyramid: bool = False
    schedule: str = "mode"          # the inputs' schedule (module docstring): "mode" or "time"
    liftoff_duration: Optional[float] = None    # s without contact; None: one step is enough


@dataclass(frozen=True)
class Replay3d(MujocoReplay):
    """The planar replay's record (:class:`~sqp_robust.analysis.mujoco_replay.MujocoReplay`:
    per sample the first failure label (None) and time, each foot's first contact time (B, k;
    NaN: none)) with each foot's impact impulse as (Λ_n, |Λ_t|) over the impact window
    (B, k, 2), and the state at the horizon's end in the project's coordinates (B, n_x);
    ``x_at`` (B, T, n_x): the states at :func:`replay_3d`'s ``times`` (the step start nearest
    each; None without them)."""

    final_x: Optional[np.ndarray] = None
    x_at: Optional[np.ndarray] = None


def sensor_mjcf(text: str, feet: Sequence[str]) -> str:
    """The MJCF ``text`` with the sensors of the module docstring for the foot ``feet``."""
    sensors = "".join(
        f'<contact name="{foot}_contact" geom1="{foot}" geom2="floor" data="found force" '
        f'reduce="none" num="1"/><framepos name="{foot}_pos" objtype="site" objname="{foot}"/>'
        f'<framelinvel name="{foot}_vel" objtype="site" objname="{foot}"/>' for foot in feet)
    return text.replace("</mujoco>", f"  <sensor>{sensors}</sensor>\n</mujoco>")


def step_inputs(plan, h: float) -> np.ndarray:
    """The plan's input at the start of every step of length ``h`` over its horizon (open
    loop, by time; (S, n_u))."""
    starts, end = plan.mode_starts, plan.mode_starts[-1]
    t = np.arange(int(np.floor((end - starts[0]) / h + 1e-9))) * h + starts[0]
    i = np.clip(np.searchsorted(starts, t + 1e-12, side="right") - 1, 0, plan.n_modes - 1)
    out = np.empty((t.size, plan.inputs[0].shape[1]))
    for mode in range(plan.n_modes):
        rows = np.flatnonzero(i == mode)
        k = np.clip(np.floor((t[rows] - starts[mode]) / plan.dts[mode] + 1e-9).astype(int), 0,
                    plan.intervals[mode] - 1)
        out[rows] = plan.inputs[mode][k]
    return out


def mode_step_inputs(plan, mode: int, h: float) -> np.ndarray:
    """Mode ``mode``'s input at the start of every step of length ``h`` over the plan's
    horizon, the time clamped into the mode's planned interval (its first input before it,
    its last after it: PROBLEMS.md "Open-loop replay"; (S, n_u))."""
    starts = plan.mode_starts
    t = np.arange(int(np.floor((starts[-1] - starts[0]) / h + 1e-9))) * h + starts[0]
    k = np.floor((t - starts[mode]) / plan.dts[mode] + 1e-9).astype(int)
    return plan.inputs[mode][np.clip(k, 0, plan.intervals[mode] - 1)]


def _switch_step(found: np.ndarray, rank, mode: int) -> Optional[int]:
    """The first step at which a foot of the (mode + 1)-th planned touchdown (the ranks'
    distinct values in order) touches (None: never, or no such touchdown)."""
    levels = sorted({r for r in rank if r is not None})
    if mode >= len(levels):
        return None
    feet = [f for f, r in enumerate(rank) if r == levels[mode]]
    return _first(found[:, feet].any(axis=1))


def _roll_sample(runner, robot, plan, rank, state0, schedule: str):
    """One sample's sensor record (S, n_sensor) and MuJoCo state after each step (S, n_state),
    rolled mode by mode."""
    mj, data = robot.mj, robot.data
    h, k = mj.opt.timestep, len(robot.points)
    if schedule == "time":
        controls = [step_inputs(plan, h)]
    else:
        controls = [mode_step_inputs(plan, m, h) for m in range(plan.n_modes)]
    steps = controls[0].shape[0]
    record = np.empty((steps, mj.nsensordata))
    trajectory = np.empty((steps, state0.shape[1]))
    state, start, mode = state0, 0, 0
    while True:
        n = steps - start
        states = np.empty((1, n, state0.shape[1]))
        sens = np.empty((1, n, mj.nsensordata))
        runner.rollout([mj], [data], state, controls[mode][None, start:], nstep=n,
                       state=states, sensordata=sens, skip_checks=True)
        found = sens[0].reshape(n, k, SENSOR_WIDTH)[:, :, 0] > 0
        cut = None if schedule == "time" or mode + 1 >= plan.n_modes else \
            _switch_step(found, rank, mode)
        if cut is None:
            record[start:], trajectory[start:] = sens[0], states[0]
            return record, trajectory
        record[start:start + cut] = sens[0, :cut]
        trajectory[start:start + cut] = states[0, :cut]
        if cut > 0:
            state = states[:, cut - 1]
        start, mode = start + cut, mode + 1


def replay_3d(robot: ms.MujocoRobot, plan, touchdown_rank: Sequence[Optional[int]],
              p_samples, x0_samples=None, settings: Replay3dSettings = Replay3dSettings(),
              feet_names: Optional[Sequence[str]] = None, times=None) -> Replay3d:
    """The plan's inputs (a :class:`~sqp_robust.replays.plan.ReplayPlan`, open loop) in MuJoCo at
    each parameter sample (rows of ``p_samples``; initial states ``x0_samples`` or the plan's
    x0).  ``touchdown_rank[f]``: the planned order of foot f's touchdown (0 first; equal ranks
    land together; None: never planned down), the mode switches of ``settings.schedule``
    ``"mode"`` (module docstring) at the j-th rank's first touchdown.  ``robot`` must carry the sensors
    (:func:`sensor_mjcf`, :func:`load_replay_robot`); ``times``: also the states there
    (``Replay3d.x_at``)."""
    import mujoco
    from mujoco import rollout

    if plan.closed_loop:
        raise ValueError("the MuJoCo replay takes open-loop plans")
    schedule = settings.schedule
    if schedule not in ("mode", "time"):
        raise ValueError(f"schedule: 'mode' or 'time', got {schedule!r}")
    mj, data = robot.mj, robot.data
    k = len(robot.points)
    if mj.nsensordata != SENSOR_WIDTH * k or len(touchdown_rank) != k:
        raise ValueError("robot needs the replay's sensors (load_replay_robot) and one "
                         "touchdown rank per foot")
    P = np.atleast_2d(np.asarray(p_samples, dtype=float))
    B, n = len(P), len(plan.x0) // 2
    X0 = np.tile(plan.x0, (B, 1)) if x0_samples is None else np.atleast_2d(
        np.asarray(x0_samples, dtype=float))
    h = mj.opt.timestep
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty((1, mujoco.mj_stateSize(mj, spec)))
    final = np.empty((B, 2 * n))
    at = None if times is None else np.rint(np.asarray(times, float) / h).astype(int)
    x_at = None if at is None else np.empty((B, len(at), 2 * n))
    out = _Outcome.start(B, k)
    names = tuple(feet_names or robot.points)
    with rollout.Rollout(nthread=0) as runner:
        for s in range(B):
            robot.set_parameters(P[s])
            mujoco.mj_resetData(mj, data)
            robot.set_state(X0[s, :n], X0[s, n:])
            mujoco.mj_getState(mj, data, state0[0], spec)
            sens, path = _roll_sample(runner, robot, plan, touchdown_rank, state0, schedule)
            final[s] = _project_state(mj, path[-1])
            for j, i in enumerate(() if at is None else at):   # the state at step i's start
                x_at[s, j] = _project_state(mj, state0[0] if i == 0 else path[i - 1])
            _label(out, s, sens.reshape(-1, k, SENSOR_WIDTH), h, touchdown_rank, names,
                   settings)
    return Replay3d(out.failure, out.when, out.touch, out.impulse, final, x_at)


def _project_state(mj, full: np.ndarray) -> np.ndarray:
    """The project's (q, q̇) of a MuJoCo full physics state (time, qpos, qvel, …)."""
    qpos, qvel = full[1:1 + mj.nq], full[1 + mj.nq:1 + mj.nq + mj.nv]
    return np.concatenate(ms.from_mujoco(qpos, qvel))


@dataclass
class _Outcome:
    failure: np.ndarray
    when: np.ndarray
    touch: np.ndarray
    impulse: np.ndarray

    @classmethod
    def start(cls, count: int, feet: int) -> "_Outcome":
        return cls(np.full(count, None, dtype=object), np.full(count, np.nan),
                   np.full((count, feet), np.nan), np.zeros((count, feet, 2)))


def _first(mask: np.ndarray) -> Optional[int]:
    hits = np.flatnonzero(mask)
    return int(hits[0]) if hits.size else None


def _outside(force: np.ndarray, ratio: float, pyramid: bool) -> np.ndarray:
    """Whether each contact-frame force (…, 3) = (normal, tangent 1, tangent 2) leaves the
    cone |F_t| ≤ ratio F_n or (``pyramid``) the inscribed 4-facet pyramid."""
    if pyramid:
        tangential = np.maximum(np.abs(force[..., 1]), np.abs(force[..., 2]))
        return tangential > ratio * np.cos(np.pi / 4) * force[..., 0]
    return np.hypot(force[..., 1], force[..., 2]) > ratio * force[..., 0]


def _label(out: _Outcome, s: int, sens: np.ndarray, h: float, rank, names, settings) -> None:
    """One sample's labels from its sensor record (S, k, 10) (module docstring)."""
    steps = sens.shape[0]
    t = np.arange(steps) * h
    found = sens[:, :, 0] > 0
    window = int(round(settings.impact_window / h))
    gap = contact_gap_runs(found[None])[0] >= liftoff_steps(settings.liftoff_duration, h)
    events = []                                     # (time, label)
    first = [_first(found[:, f]) for f in range(found.shape[1])]
    for f, i in enumerate(first):
        if i is None:
            if rank[f] is not None:
                events.append((t[-1], "missed_touchdown"))
            continue
        out.touch[s, f] = t[i]
        earlier = [g for g in range(len(first)) if rank[g] is not None and rank[f] is not None
                   and rank[g] < rank[f]]
        if rank[f] is None or any(first[g] is None or first[g] > i for g in earlier):
            events.append((t[i], "unplanned_contact"))
        force = sens[:, f, 1:4]
        hit = slice(i, min(i + window, steps))
        impulse = force[hit].sum(axis=0) * h
        out.impulse[s, f] = impulse[0], np.hypot(impulse[1], impulse[2])
        ratio = settings.force_ratio
        if ratio is not None and _outside(impulse[None], ratio, settings.pyramid)[0]:
            events.append((t[min(i + window, steps - 1)], "impact_slip"))
        after = slice(i + window, steps)
        lift = _first(gap[after, f])
        if lift is not None:
            events.append((t[i + window + lift], f"{names[f]}_liftoff"))
        speed = np.hypot(sens[after, f, 7], sens[after, f, 8])
        slips = speed > settings.slip_speed
        if ratio is not None:
            slips |= _outside(force[after], ratio, settings.pyramid)
        slips &= found[after, f]
        slip = _first(slips)
        if slip is not None:
            label = "impact_slip" if slip < window else f"{names[f]}_slip"
            events.append((t[i + window + slip], label))
    if events:
        out.when[s], out.failure[s] = min(events, key=lambda e: e[0])


def load_replay_robot(robot, coordinates, points, uncertain=(), law=ms.JointLaw(),
                      settings: Replay3dSettings = Replay3dSettings(),
                      gravity: float = 9.81) -> ms.MujocoRobot:
    """The :class:`~sqp_robust.analysis.mujoco_solo3d.MujocoRobot` of a URDF robot with the
    replay's sensors."""
    text = ms.robot_mjcf(robot, points, payloads=ms.payloads_of(uncertain), law=law,
                         contact=settings.contact, gravity=gravity)
    text = sensor_mjcf(text, ms.point_names(points))
    return ms.MujocoRobot(text, coordinates, points, ms.parameter_targets(uncertain))

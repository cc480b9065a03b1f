"""The MuJoCo replay of :mod:`sqp_robust.analysis.mujoco_replay` with the stepping in MuJoCo's C
loop (``mujoco.rollout``) and the labelling vectorised over the samples in NumPy (issue 37;
optional ``validate`` extra).

What is counted is that of :func:`~sqp_robust.analysis.mujoco_replay.replay_in_mujoco` (the
step-by-step Python loop, kept as the reference): the same checks at the same steps, so the
same label at the same time for every sample (``tests/analysis/test_mujoco_replay.py`` compares them
sample for sample).  The quantities the loop read from ``mjData`` after each ``mj_step`` are
recorded by the rollout for every step:

* the contact force (F_n, F_t1, F_t2) of each foot with the floor — two ``contact`` sensors
  (MuJoCo computes sensors at the start of a step, as the loop's ``mj_contactForce`` read the
  forces of the step just taken; the sensor's tangential axes point the other way, flipped);
* the foot's position and velocity along the floor, from the recorded states with the
  quadruped's planar kinematics: the loop read ``mj_jacSite`` (kinematics at the start of the
  step) times ``qvel`` (after it), so here the configuration before the step and the velocity
  after it; the foot height that decides where the loop stepped one step at a time
  (``_near_impact``) likewise at the start of the last step.

Inputs are open loop and piecewise constant over each check period, as in the loop, under the
settings' ``schedule``: by the mode the robot is in (each sample its own controls: a segment
is rolled with its current mode's controls and, where a step's start has the next planned
touchdown's foot down, rolled again from the segment's start with the next mode's controls
from that step, :func:`_roll_modes`) or by time.  The
horizon is rolled out in segments of :data:`SEGMENT_STEPS` steps; a sample that has failed is
not rolled out further (``stop``).  Each sample keeps MuJoCo's constraint-solver warm start
across segments (``initial_warmstart``), so a segmented rollout is the continuous one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from sqp_robust.analysis import mujoco_replay as mr
from sqp_robust.models import planar_quadruped as pq

SEGMENT_STEPS = 500        # steps per rollout call and sample (a multiple of check_every is used)

BATCH_SAMPLES = 256        # samples labelled together (memory ≈ 256 · 500 · 23 doubles)

FEET = ("front", "rear")
LEG_JOINTS = ((1.0, 3, 4), (-1.0, 5, 6))    # (side of the body, α index, κ index) in qpos
NEAR_FLOOR = 2e-3          # m: a foot this close to the floor before its touchdown is stepped singly


def sensor_mjcf(settings: mr.ContactSettings = mr.CONTACT_SETTINGS,
                parameters=pq.NOMINAL_PARAMETERS) -> str:
    """:func:`~sqp_robust.analysis.mujoco_replay.quadruped_mjcf` with one ``contact`` sensor
    per foot (``found``, then the force in the contact frame)."""
    sensors = "".join(f'<contact name="{foot}_contact" geom1="{foot}_foot" geom2="floor" '
                      'data="found force" reduce="none" num="1"/>' for foot in FEET)
    text = mr.quadruped_mjcf(settings, parameters)
    return text.replace("</mujoco>", f"  <sensor>{sensors}</sensor>\n</mujoco>")


def foot_kinematics(qpos_before: np.ndarray, qvel_after: np.ndarray):
    """Foot height z (…, 2) at MuJoCo's ``qpos_before`` and the foot's velocity along the
    floor (…, 2): the site Jacobian at ``qpos_before`` times ``qvel_after`` (front, rear)."""
    half, l1, l2 = pq.BODY_LENGTH / 2, pq.THIGH_LENGTH, pq.SHANK_LENGTH
    theta, rate = qpos_before[..., 2], qvel_after[..., 2]
    z, vx = [], []
    for side, ia, ik in LEG_JOINTS:
        thigh = theta + qpos_before[..., ia]
        shank = thigh + qpos_before[..., ik]
        thigh_rate = rate + qvel_after[..., ia]
        z.append(qpos_before[..., 1] + side * half * np.sin(theta) + l1 * np.sin(thigh)
                 + l2 * np.sin(shank))
        vx.append(qvel_after[..., 0] - side * half * np.sin(theta) * rate
                  - l1 * np.sin(thigh) * thigh_rate
                  - l2 * np.sin(shank) * (thigh_rate + qvel_after[..., ik]))
    return np.stack(z, axis=-1), np.stack(vx, axis=-1)


@dataclass
class _Labels:
    """The labelling state of a batch: per sample its first failure (``None``) and time,
    touchdown times (B, 2), impact impulses (B, 2, 3), whether it still runs."""

    failure: np.ndarray
    when: np.ndarray
    touch: np.ndarray
    impulse: np.ndarray
    running: np.ndarray
    stop: bool

    @classmethod
    def start(cls, count: int, stop: bool) -> "_Labels":
        return cls(np.full(count, None, dtype=object), np.full(count, np.nan),
                   np.full((count, 2), np.nan), np.zeros((count, 2, 3)),
                   np.ones(count, dtype=bool), stop)

    def report(self, rows: np.ndarray, labels, times: np.ndarray) -> None:
        """The samples ``rows`` (indices) found ``labels`` at ``times``: kept if first."""
        if rows.size == 0:
            return
        first = self.failure[rows] == None  # noqa: E711  (object array)
        rows, labels, times = rows[first], np.broadcast_to(labels, first.shape)[first], \
            times[first]
        self.failure[rows] = labels
        self.when[rows] = times
        if self.stop:
            self.running[rows] = False


@dataclass(frozen=True)
class _Segment:
    """The recorded steps of the running samples ``rows`` (indices into the batch): time
    after each step (A, S), contact found (A, S, 2), force (A, S, 2, 3), foot height before
    the step (A, S, 2) and velocity along the floor (A, S, 2); ``gap``: the steps without
    contact up to each step (A, S, 2; :func:`~sqp_robust.analysis.mujoco_replay.contact_gap_runs`)."""

    rows: np.ndarray
    time: np.ndarray
    found: np.ndarray
    force: np.ndarray
    height: np.ndarray
    speed: np.ndarray
    gap: Optional[np.ndarray] = None


def _check(labels: _Labels, seg: _Segment, n: int, mask: np.ndarray, dt: np.ndarray,
           settings: mr.ContactSettings) -> None:
    """The loop's ``_foot_events`` after step ``n`` of the segment, for the samples ``mask``
    (over the segment's rows), the impulse over ``dt`` (per row): each foot's first event
    (``done`` after it), the front foot's reported first."""
    rows, t = seg.rows, seg.time[:, n]
    ratio = settings.force_ratio
    for leg, name in enumerate(FEET):
        done = ~mask
        has = seg.found[:, n, leg]
        touch = labels.touch[rows, leg]
        fresh = np.isnan(touch)
        new = fresh & has & ~done
        labels.touch[rows[new], leg] = t[new]
        if leg == 1:
            unplanned = new & np.isnan(labels.touch[rows, 0])
            labels.report(rows[unplanned], "unplanned_contact", t[unplanned])
            done = done | unplanned
        go = ~done & ~(fresh & ~has)
        since = t - labels.touch[rows, leg]
        window = go & (since < settings.impact_window)
        add = window & has
        labels.impulse[rows[add], leg] += seg.force[add, n, leg] * dt[add, None]
        go &= ~window
        if ratio is not None:
            imp = labels.impulse[rows, leg]
            kick = go & (since - dt < settings.impact_window) & \
                (np.hypot(imp[:, 1], imp[:, 2]) > ratio * imp[:, 0])
            labels.report(rows[kick], "impact_slip", t[kick])
            done, go = done | kick, go & ~kick
        off = go & ~has
        lift = off if settings.liftoff_height is None else \
            off & (seg.height[:, n, leg] > settings.liftoff_height)
        if settings.liftoff_duration is not None:
            lift = lift & (seg.gap[:, n, leg] >= mr.liftoff_steps(settings.liftoff_duration,
                                                                  settings.timestep))
        labels.report(rows[lift], f"{name}_liftoff", t[lift])
        done, go = done | off, go & ~off
        f = seg.force[:, n, leg]
        slips = np.abs(seg.speed[:, n, leg]) > settings.slip_speed
        if ratio is not None:
            slips |= np.hypot(f[:, 1], f[:, 2]) > ratio * f[:, 0]
        slip = go & slips
        early = since < 2 * settings.impact_window
        labels.report(rows[slip], np.where(early[slip], "impact_slip", f"{name}_slip"),
                      t[slip])


def _label_segment(labels: _Labels, seg: _Segment, carry: tuple, k: int, h: float,
                   settings: mr.ContactSettings) -> None:
    """Every check period of the segment as the loop ran it: stepped one step at a time (a
    check after each) when a foot is near the floor before its touchdown or in its impact
    window at the period's start, else ``k`` steps and one check.  ``carry``: the foot
    heights and time the loop saw at the segment's start."""
    height0, time0 = carry
    for base in range(0, seg.time.shape[1], k):
        if base == 0:
            height, now = height0, time0
        else:
            height, now = seg.height[:, base - 1], seg.time[:, base - 1]
        touch = labels.touch[seg.rows]
        untouched = np.isnan(touch)
        near = (untouched & (height < NEAR_FLOOR)) | \
            (~untouched & (now[:, None] - touch < settings.impact_window + 1e-4))
        single = near.any(axis=1)
        running = labels.running[seg.rows]
        if not (single & running).any():
            _check(labels, seg, base + k - 1, running, np.full(len(seg.rows), h * k), settings)
            continue
        dt = np.where(single, h, h * k)
        for i in range(k):
            running = labels.running[seg.rows]
            mask = running & (single | (i == k - 1))
            _check(labels, seg, base + i, mask, dt, settings)


def replay_rollout(plan, p_samples, x0_samples=None,
                   settings: mr.ContactSettings = mr.CONTACT_SETTINGS, check_every: int = 10,
                   stop: bool = True) -> mr.MujocoReplay:
    """:func:`~sqp_robust.analysis.mujoco_replay.replay_in_mujoco` (same arguments, same
    :class:`~sqp_robust.analysis.mujoco_replay.MujocoReplay`, the same labels at the same
    times) with the steps in ``mujoco.rollout`` and the checks vectorised (module docstring)."""
    import mujoco

    if plan.closed_loop:
        raise ValueError("the MuJoCo replay takes open-loop plans")
    if check_every < 1:
        raise ValueError(f"check_every must be at least 1, got {check_every}")
    mj = mujoco.MjModel.from_xml_string(sensor_mjcf(settings))
    data = mujoco.MjData(mj)
    P = np.atleast_2d(np.asarray(p_samples, dtype=float))
    X0 = np.tile(plan.x0, (len(P), 1)) if x0_samples is None else \
        np.atleast_2d(np.asarray(x0_samples, dtype=float))
    _, inputs, switch = mr.input_schedules(plan, settings.timestep * check_every,
                                           settings.schedule)
    controls = np.repeat(inputs, check_every, axis=1)          # (modes, steps, n_u)
    parts = [_replay_batch(mj, data, (controls, switch), P[b:b + BATCH_SAMPLES],
                           X0[b:b + BATCH_SAMPLES], settings, check_every, stop)
             for b in range(0, len(P), BATCH_SAMPLES)]
    return mr.MujocoReplay(*(np.concatenate([getattr(part, name) for part in parts])
                             for name in ("failure", "failure_time", "touchdowns",
                                          "impulses")))


def _replay_batch(mj, data, schedule, P, X0, settings, check_every: int, stop: bool):
    """:func:`replay_rollout` of one batch of samples (memory O(batch · segment));
    ``schedule``: (controls per mode (M, steps, n_u), switch feet)."""
    controls, switch = schedule
    states, warm = _initial_states(mj, data, X0), np.zeros((len(P), mj.nv))
    modes, gaps = np.zeros(len(P), dtype=int), np.zeros((len(P), 2), dtype=int)
    labels = _Labels.start(len(P), stop)
    height, _ = foot_kinematics(X0[:, :7] @ mr._TO_MUJOCO.T, np.zeros((len(P), 7)))
    carry = (height, np.zeros(len(P)))
    segment = max(1, SEGMENT_STEPS // check_every) * check_every
    for start in range(0, controls.shape[1], segment):
        rows = np.flatnonzero(labels.running)
        if rows.size == 0:
            break
        seg, states[rows], warm[rows], modes[rows] = _roll(
            mj, data, P, rows, (states[rows], warm[rows], modes[rows]),
            (controls[:, start:start + segment], switch))
        seg = replace(seg, gap=mr.contact_gap_runs(seg.found, gaps[rows]))
        gaps[rows] = seg.gap[:, -1]
        _label_segment(labels, seg, (carry[0][rows], carry[1][rows]), check_every,
                       mj.opt.timestep, settings)
        carry[0][rows], carry[1][rows] = seg.height[:, -1], seg.time[:, -1]
    missed = np.flatnonzero((labels.failure == None) & np.isnan(labels.touch).any(axis=1))  # noqa: E711
    labels.report(missed, "missed_touchdown", carry[1][missed])
    return mr.MujocoReplay(labels.failure, labels.when, labels.touch, labels.impulse)


def _initial_states(mj, data, X0: np.ndarray) -> np.ndarray:
    """MuJoCo's full physics state (time 0) of each initial state (the model's x0)."""
    import mujoco

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    out = np.empty((len(X0), mujoco.mj_stateSize(mj, spec)))
    for s, x in enumerate(X0):
        mujoco.mj_resetData(mj, data)
        mr.set_state(data, x)
        mujoco.mj_getState(mj, data, out[s], spec)
    return out


def _roll(mj, data, P, rows, start, schedule):
    """Roll the samples ``rows`` (parameters ``P[rows]``) over a segment from ``start`` =
    (states, solver warm starts, modes) under ``schedule`` = (the segment's controls per mode
    (M, S, n_u), switch feet); returns the recorded :class:`_Segment` and the final states,
    warm starts and modes."""
    from mujoco import rollout

    states, warm, modes = start
    controls, switch = schedule
    steps = controls.shape[1]
    out = np.empty((len(rows), steps, states.shape[1]))
    sens = np.empty((len(rows), steps, mj.nsensordata))
    final_warm, final_mode = np.empty_like(warm), np.empty_like(modes)
    with rollout.Rollout(nthread=0) as runner:
        for i, s in enumerate(rows):
            mr.set_parameters(mj, P[s])

            def run(ctrl):
                runner.rollout([mj], [data], states[i:i + 1], ctrl[None], nstep=steps,
                               initial_warmstart=warm[i:i + 1], state=out[i:i + 1],
                               sensordata=sens[i:i + 1], skip_checks=True)
                return sens[i].reshape(steps, 2, 4)[:, :, 0] > 0

            final_mode[i] = _roll_modes(run, controls, switch, int(modes[i]))
            final_warm[i] = data.qacc_warmstart
    nq = mj.nq
    qpos, qvel = out[:, :, 1:1 + nq], out[:, :, 1 + nq:1 + nq + mj.nv]
    before = np.concatenate([states[:, None, 1:1 + nq], qpos[:, :-1]], axis=1)
    height, speed = foot_kinematics(before, qvel)
    sens = sens.reshape(len(rows), steps, 2, 4)
    force = sens[..., 1:] * np.array([1.0, -1.0, -1.0])
    seg = _Segment(rows, out[:, :, 0], sens[..., 0] > 0, force, height, speed)
    return seg, out[:, -1], final_warm, final_mode


def _roll_modes(run, controls, switch, mode: int) -> int:
    """One sample's segment under the mode schedule: ``run(ctrl)`` rolls the segment from its
    start (state and warm start) and returns the feet found on the floor at each step's
    start (S, 2); a step whose start has the next planned touchdown's foot down takes the next
    mode's controls from that step on and the segment is rolled again from its start (the
    steps before are the same, the warm start exact).  Returns the mode at the end."""
    ctrl = controls[mode]
    found, first = run(ctrl), 0
    while mode < len(switch):
        hits = np.flatnonzero(found[first:, switch[mode]])
        if hits.size == 0:
            break
        first += int(hits[0])
        mode = mr.advance_mode(mode, switch, lambda foot: bool(found[first, foot]))
        ctrl = np.concatenate([ctrl[:first], controls[mode, first:]])
        found = run(ctrl)
    return mode

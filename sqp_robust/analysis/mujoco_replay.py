"""The built-in planar quadruped in MuJoCo: an engine nobody here wrote, as a validation tool
(issue 37; optional ``validate`` extra, ``pip install mujoco``).

:func:`quadruped_mjcf` writes the MJCF of ``models/planar_quadruped.py``: the body on a planar
base (slide x, slide z, hinge about −y so that positive pitch turns x towards +z, as the
model's θ), per leg a thigh and a shank body on hinges (MuJoCo's knee coordinate is the
relative angle κ = β − α; the model measures α and β from the body's axis), the rotor inertia
J_r as each leg body's inertia about its joint (it turns at the absolute rate θ̇ + q̇_j, as in
the model's T), legs of mass ``LEG_MASS`` (MuJoCo needs a positive mass; 1e-9 kg against the
body's 5 kg), and the parallel springs and dampers with the joint torques as affine actuators
on fixed tendons α and β = α + κ (force u − k(q − q_rest) − b q̇ along the model's coordinate).
Each foot is a sphere of radius ``FOOT_RADIUS`` on a floor at z = −r, so that it touches the
floor when the model's foot point reaches z = 0.

:func:`flight_acceleration_error` checks MuJoCo's flight dynamics against the project's at
given states; :func:`replay_in_mujoco` replays a plan's inputs (open loop, under the project's
input model — by time and by the mode the robot is in — or by time alone:
``ContactSettings.schedule``) at parameter samples and labels each sample's first failure with the
replay's labels (module :data:`CONTACT_SETTINGS` documents the contact).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from sqp_robust.models import planar_quadruped as pq

LEG_MASS = 1e-9          # kg per leg body (MuJoCo needs mass > 0)
FOOT_RADIUS = 1e-3       # m


@dataclass(frozen=True)
class ContactSettings:
    """How MuJoCo's contact is set up: soft-constraint time constant and damping ratio
    (``solref``), friction μ, the elliptic cone, the time step; ``slip_speed``: a foot in a
    planned stance moving faster than this along the ground is a slip; ``impact_window``:
    the compliant impact — a foot is not checked for this long after its first contact, and
    a slip found within the next ``impact_window`` is ``impact_slip`` (the impact did not
    stop it), later ``{foot}_slip``.  ``schedule``: ``"mode"`` (the project's input model,
    PROBLEMS.md "Open-loop replay": the input of the mode the robot is in — it enters the
    next planned mode at the first step whose start has that mode's new foot on the floor —
    at the check period's start time, clamped into the mode's planned interval: its first
    input before it, its last after it) or ``"time"`` (the planned mode's input at the
    period's start, whatever the robot does; the replay of every count before 2026-12-25).
    ``liftoff_height``: a planted foot without contact is ``{foot}_liftoff`` only when it is
    higher than this above the floor (a step without contact below it is a contact flicker:
    not a failure, not checked for slip); None: at any step without contact (the default;
    docs/notes/2026-12-25-mujoco-planar.md shows the nanometre flickers this counts at a
    hard contact).  ``liftoff_duration``: a planted foot without contact is
    ``{foot}_liftoff`` only when it has had no contact at the start of each of its last
    :func:`liftoff_steps` steps (⌈duration / timestep⌉; a shorter loss of contact is a
    flicker: not a failure, not checked for slip; with ``liftoff_height`` both must hold);
    None: one step without contact is enough (the default).
    docs/notes/2026-12-25-mujoco-3d-counts.md: a loaded foot's flicker lasts one step, the
    contact's time constant (``solref``, raised to two steps by MuJoCo) is the proposed
    duration."""

    timestep: float = 1e-5
    time_constant: float = 2e-4
    damping_ratio: float = 10.0      # overdamped: at 1 the massless-leg foot bounces off
    friction: float = pq.FRICTION
    slip_speed: float = 0.02
    impact_window: float = 2e-3
    force_ratio: Optional[float] = None   # also a slip: |F_t| > this · F_n (sticking runs)
    impedance: Optional[float] = None     # solimp d_0 = d_width; None: MuJoCo's (0.9, 0.95)
    schedule: str = "mode"                # the inputs' schedule: "mode" or "time" (below)
    liftoff_height: Optional[float] = None   # m; None: any step without contact is a liftoff
    liftoff_duration: Optional[float] = None   # s without contact; None: one step is enough


CONTACT_SETTINGS = ContactSettings()


def liftoff_steps(duration: Optional[float], timestep: float) -> int:
    """The consecutive steps without contact that make a planted foot's loss of contact a
    liftoff: ⌈``duration`` / ``timestep``⌉ (at least 1), 1 for None (any step)."""
    if duration is None:
        return 1
    if not duration > 0:
        raise ValueError(f"liftoff_duration must be positive (s), got {duration!r}")
    return max(1, int(np.ceil(duration / timestep - 1e-9)))


def contact_gap_runs(found: np.ndarray, carry=0) -> np.ndarray:
    """Per step (axis 1 of ``found`` (A, S, …), whether the step's start has the contact)
    the number of consecutive steps up to and including it without contact; ``carry``
    (A, …): the run at the end of the previous segment."""
    found = np.asarray(found, dtype=bool)
    shape = [1] * found.ndim
    shape[1] = found.shape[1]
    step = np.arange(found.shape[1]).reshape(shape)
    last = np.maximum.accumulate(np.where(found, step, -1), axis=1)
    carried = np.broadcast_to(np.asarray(carry), found[:, 0].shape)[:, None]
    return np.where(last < 0, step + 1 + carried, step - last)


def quadruped_mjcf(settings: ContactSettings = CONTACT_SETTINGS,
                   parameters=pq.NOMINAL_PARAMETERS) -> str:
    """The MJCF text of the planar quadruped at ``parameters`` = (m, I, k, b)."""
    m, inertia, k, b = (float(v) for v in parameters)
    half, l1, l2, jr = pq.BODY_LENGTH / 2, pq.THIGH_LENGTH, pq.SHANK_LENGTH, pq.ROTOR_INERTIA
    r = FOOT_RADIUS
    axis = 'axis="0 -1 0"'

    def leg(name, sign):
        return f"""
      <body name="{name}_thigh" pos="{sign * half} 0 0">
        <joint name="alpha_{name}" type="hinge" {axis}/>
        <inertial pos="0 0 0" mass="{LEG_MASS}" diaginertia="{jr} {jr} {jr}"/>
        <body name="{name}_shank" pos="{l1} 0 0">
          <joint name="kappa_{name}" type="hinge" {axis}/>
          <inertial pos="0 0 0" mass="{LEG_MASS}" diaginertia="{jr} {jr} {jr}"/>
          <geom name="{name}_foot" type="sphere" size="{r}" pos="{l2} 0 0"
                friction="{settings.friction} 0.005 0.0001"/>
          <site name="{name}_foot" pos="{l2} 0 0"/>
        </body>
      </body>"""

    tendons, actuators = [], []
    for name, f in (("front", "f"), ("rear", "r")):
        for angle, rest, coefs in (("alpha", pq.ALPHA_REST, ((f"alpha_{name}", 1),)),
                                   ("beta", pq.BETA_REST,
                                    ((f"alpha_{name}", 1), (f"kappa_{name}", 1)))):
            joints = "".join(f'<joint joint="{j}" coef="{c}"/>' for j, c in coefs)
            tendons.append(f'<fixed name="{angle}_{f}">{joints}</fixed>')
            actuators.append(f'<general name="tau_{angle}_{f}" tendon="{angle}_{f}" '
                             f'gainprm="1" biastype="affine" biasprm="{k * rest} {-k} {-b}" '
                             'ctrllimited="false"/>')
    return f"""<mujoco model="planar_quadruped">
  <option timestep="{settings.timestep}" gravity="0 0 {-pq.GRAVITY}" cone="elliptic"
          integrator="implicitfast"/>
  <default><geom solref="{settings.time_constant} {settings.damping_ratio}" condim="3"{_solimp(settings)}/></default>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1" pos="0 0 {-r}"
          friction="{settings.friction} 0.005 0.0001"/>
    <body name="body">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <joint name="theta" type="hinge" {axis}/>
      <inertial pos="0 0 0" mass="{m}" diaginertia="{inertia} {inertia} {inertia}"/>
      {leg("front", 1.0)}
      {leg("rear", -1.0)}
    </body>
  </worldbody>
  <tendon>{"".join(tendons)}</tendon>
  <actuator>{"".join(actuators)}</actuator>
</mujoco>
"""


# model q = (x, z, θ, α_f, β_f, α_r, β_r) ↔ MuJoCo qpos = (x, z, θ, α_f, κ_f, α_r, κ_r)
_TO_MUJOCO = np.eye(7)
_TO_MUJOCO[4, 3] = _TO_MUJOCO[6, 5] = -1.0          # κ = β − α
_FROM_MUJOCO = np.linalg.inv(_TO_MUJOCO)


def load(settings: ContactSettings = CONTACT_SETTINGS, parameters=pq.NOMINAL_PARAMETERS):
    """(mujoco.MjModel, mujoco.MjData) of :func:`quadruped_mjcf`."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(quadruped_mjcf(settings, parameters))
    return model, mujoco.MjData(model)


def set_parameters(mj, parameters) -> None:
    """(m, I, k, b) into a loaded model: the body's mass and inertia, the actuators' bias."""
    m, inertia, k, b = (float(v) for v in parameters)
    body = mj.body("body").id
    mj.body_mass[body] = m
    mj.body_inertia[body] = inertia
    rests = (pq.ALPHA_REST, pq.BETA_REST) * 2
    for a, rest in enumerate(rests):
        mj.actuator_biasprm[a, :3] = (k * rest, -k, -b)


def set_state(data, x) -> None:
    """The model's state x = (q, q̇) into MuJoCo's qpos, qvel."""
    n = 7
    data.qpos[:] = _TO_MUJOCO @ x[:n]
    data.qvel[:] = _TO_MUJOCO @ x[n:2 * n]


def state_of(data) -> np.ndarray:
    return np.concatenate([_FROM_MUJOCO @ data.qpos, _FROM_MUJOCO @ data.qvel])


def flight_acceleration_error(states, inputs, parameters) -> float:
    """max |q̈_MuJoCo − q̈_model| / max(1, |q̈_model|) over flight states (B, n_x), inputs
    (B, n_u) (order τ_α_f, τ_β_f, τ_α_r, τ_β_r) and parameters (B, n_p)."""
    import mujoco

    from sqp_robust.compiled.model import load_model

    model = load_model("planar_quadruped")
    flight = model.mode("flight")
    mj, data = load(ContactSettings())
    mj.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT     # flight: no contact
    worst = 0.0
    for x, u, p in zip(states, inputs, parameters):
        set_parameters(mj, p)
        set_state(data, x)
        data.ctrl[:] = u
        mujoco.mj_forward(mj, data)
        ours = flight.dynamics(model.stack(x, u, p, 0.0))[0].value[7:]
        theirs = _FROM_MUJOCO @ data.qacc
        worst = max(worst, float(np.max(np.abs(theirs - ours)) / max(1.0, np.abs(ours).max())))
    return worst


@dataclass(frozen=True)
class MujocoReplay:
    """Per sample: its first failure label (None) and time, the touchdown times (B, 2:
    front, rear; NaN if none) and each foot's impulse (Λ_n, Λ_t1, Λ_t2) over its impact
    window (B, 2, 3; contact frame)."""

    failure: np.ndarray
    failure_time: np.ndarray
    touchdowns: np.ndarray
    impulses: np.ndarray

    def counts(self) -> dict:
        labels = [f for f in self.failure if f is not None]
        return {label: labels.count(label) for label in sorted(set(labels))}


def replay_in_mujoco(plan, p_samples, x0_samples=None,
                     settings: ContactSettings = CONTACT_SETTINGS,
                     check_every: int = 10, stop: bool = True) -> MujocoReplay:
    """A plan's inputs (a :class:`~sqp_robust.replays.plan.ReplayPlan`, open loop) replayed in
    MuJoCo at each parameter sample.  Every ``check_every`` steps: a foot touching the floor
    before its planned turn (the rear before the front) is ``unplanned_contact``; a foot
    down that moves along the floor faster than ``slip_speed`` is ``{foot}_slip``, or
    ``impact_slip`` within ``impact_window`` of its touchdown; a foot that leaves the floor
    after its touchdown is ``{foot}_liftoff``; a foot not down at the horizon's end is
    ``missed_touchdown``.  ``stop=False`` goes on past a failure (the touchdown times)."""
    import mujoco

    if plan.closed_loop:
        raise ValueError("the MuJoCo replay takes open-loop plans")
    mj, data = load(settings)
    P = np.atleast_2d(np.asarray(p_samples, dtype=float))
    B = len(P)
    X0 = np.tile(plan.x0, (B, 1)) if x0_samples is None else np.asarray(x0_samples, float)
    failure = np.full(B, None, dtype=object)
    when = np.full(B, np.nan)
    touch = np.full((B, 2), np.nan)
    impulse = np.zeros((B, 2, 3))
    floor = mj.geom("floor").id
    ids = [(mj.geom(f"{leg}_foot").id, mj.site(f"{leg}_foot").id, floor, leg)
           for leg in ("front", "rear")]
    schedule = input_schedules(plan, settings.timestep * check_every, settings.schedule)
    for s in range(B):
        mujoco.mj_resetData(mj, data)
        set_parameters(mj, P[s])
        set_state(data, X0[s])
        mujoco.mj_forward(mj, data)
        failure[s], when[s] = _run_one(mj, data, schedule, check_every, settings, ids,
                                       _Feet(touch[s], impulse[s]), stop)
    return MujocoReplay(failure, when, touch, impulse)


def _solimp(settings: ContactSettings) -> str:
    d = settings.impedance
    return "" if d is None else f' solimp="{d:.17g} {d:.17g} 0.001 0.5 2"'


MODE_FEET = {"flight": (), "front_stance": (0,), "double_stance": (0, 1)}   # feet down


def switch_feet(plan) -> tuple:
    """Per planned mode but the last, the foot (0 front, 1 rear) whose first contact enters
    the next planned mode (the quadruped's modes, :data:`MODE_FEET`)."""
    unknown = [m for m in plan.modes if m not in MODE_FEET]
    if unknown:
        raise ValueError(f"the mode schedule knows the modes {', '.join(MODE_FEET)}, "
                         f"not {unknown[0]!r}")
    out = []
    for before, after in zip(plan.modes, plan.modes[1:]):
        new = set(MODE_FEET[after]) - set(MODE_FEET[before])
        if len(new) != 1 or not set(MODE_FEET[before]) <= set(MODE_FEET[after]):
            raise ValueError(f"the mode schedule needs one touchdown per switch, not "
                             f"{before} -> {after}")
        out.append(new.pop())
    return tuple(out)


def input_schedules(plan, dt_check: float, schedule: str = "mode"):
    """(times, inputs (M, P, n_u), switch feet) of the check periods: ``"mode"``: per planned
    mode its input at each period's start time clamped into the mode's planned interval (its
    first input before it, its last after it), the modes entered at :func:`switch_feet`'s
    touchdowns; ``"time"``: one row of the planned mode's input at the period's start, no
    switches (:func:`_input_schedule`)."""
    times, by_time = _input_schedule(plan, dt_check)
    if schedule == "time":
        return times, by_time[None], ()
    if schedule != "mode":
        raise ValueError(f"schedule: 'mode' or 'time', got {schedule!r}")
    switch = switch_feet(plan)
    starts = plan.mode_starts
    rows = []
    for m in range(plan.n_modes):
        k = np.clip(np.floor((times - starts[m]) / plan.dts[m] + 1e-9).astype(int), 0,
                    plan.intervals[m] - 1)
        rows.append(plan.inputs[m][k])
    return times, np.stack(rows), switch


def advance_mode(mode: int, switch: tuple, down) -> int:
    """The mode after ``mode`` when the feet ``down(foot)`` touch: every next planned
    touchdown whose foot is down, in order."""
    while mode < len(switch) and down(switch[mode]):
        mode += 1
    return mode


def _input_schedule(plan, dt_check: float):
    """(times, inputs): the input applied over each check period (open loop, by time)."""
    end = plan.mode_starts[-1]
    times = np.arange(0.0, end, dt_check)
    inputs = np.empty((times.size, plan.inputs[0].shape[1]))
    starts = plan.mode_starts
    for n, t in enumerate(times):
        i = int(np.clip(np.searchsorted(starts, t + 1e-12, side="right") - 1, 0, plan.n_modes - 1))
        k = int(np.clip(np.floor((t - starts[i]) / plan.dts[i] + 1e-9), 0, plan.intervals[i] - 1))
        inputs[n] = plan.inputs[i][k]
    return times, inputs


def _foot_force(mj, data, geom: int, floor: int, f6) -> Optional[np.ndarray]:
    """(F_n, F_t1, F_t2) of the foot's contact with the floor (contact frame), or None."""
    import mujoco

    for i, c in enumerate(data.contact[:data.ncon]):
        if {c.geom1, c.geom2} == {geom, floor}:
            mujoco.mj_contactForce(mj, data, i, f6)
            return f6[:3].copy()
    return None


@dataclass
class _Feet:
    """Per foot of one sample: touchdown time and the impulse (Λ_n, Λ_t1, Λ_t2) of its
    impact."""

    touch: np.ndarray
    impulse: np.ndarray
    gap: np.ndarray = None      # per foot: consecutive steps without contact (liftoff_duration)


def _foot_events(mj, data, settings, ids, feet: _Feet, jac, f6, dt: float):
    """The failure this check finds (label or None: the front foot's before the rear's);
    touchdowns and impact impulses (over the last ``dt``) recorded in ``feet`` for both feet,
    also after a failure (``stop=False`` records every touchdown)."""
    found = None
    for leg, foot in enumerate(ids):
        label = _leg_event(mj, data, settings, leg, foot, feet, jac, f6, dt)   # both feet
        found = found or label
    return found


def _leg_event(mj, data, settings, leg, ids, feet: _Feet, jac, f6, dt: float):
    """One foot's part of :func:`_foot_events`."""
    import mujoco

    geom, site, floor, name = ids
    force = _foot_force(mj, data, geom, floor, f6)
    if np.isnan(feet.touch[leg]):
        if force is None:
            return None
        feet.touch[leg] = data.time
        if leg == 1 and np.isnan(feet.touch[0]):
            return "unplanned_contact"
    since = data.time - feet.touch[leg]
    if since < settings.impact_window:        # the compliant impact: its impulse
        if force is not None:
            feet.impulse[leg] += force * dt
        return None
    ratio = settings.force_ratio
    if ratio is not None and since - dt < settings.impact_window and \
            np.hypot(*feet.impulse[leg, 1:]) > ratio * feet.impulse[leg, 0]:
        return "impact_slip"
    if force is None:
        high = settings.liftoff_height is None or \
            data.site_xpos[site][2] > settings.liftoff_height      # at the step's start
        long = settings.liftoff_duration is None or feet.gap[leg] >= liftoff_steps(
            settings.liftoff_duration, mj.opt.timestep)
        return f"{name}_liftoff" if high and long else None
    mujoco.mj_jacSite(mj, data, jac, None, site)
    slips = abs(float(jac[0] @ data.qvel)) > settings.slip_speed or (
        ratio is not None and np.hypot(*force[1:]) > ratio * force[0])
    if slips:
        return "impact_slip" if since < 2 * settings.impact_window else f"{name}_slip"
    return None


def _near_impact(mj, data, ids, feet: _Feet, settings) -> bool:
    """Whether a foot is within 2 mm of the floor before its touchdown or in its impact
    window (stepped one time step at a time there, for the impulse)."""
    for leg, (geom, site, _, _) in enumerate(ids):
        if np.isnan(feet.touch[leg]):
            if data.site_xpos[site][2] < 2e-3:
                return True
        elif data.time - feet.touch[leg] < settings.impact_window + 1e-4:
            return True
    return False


def _touching(data, geom: int, floor: int) -> bool:
    return any({c.geom1, c.geom2} == {geom, floor} for c in data.contact[:data.ncon])


def _run_one(mj, data, schedule, check_every, settings, ids, feet: _Feet, stop: bool = True):
    """One sample's replay; returns (first failure label or None, its time).  ``stop``:
    end at the first failure (else go on to the horizon, recording the touchdowns).  Under
    the mode schedule every step is ``mj_step1`` (its contacts decide the mode), the input,
    ``mj_step2``."""
    import mujoco

    _, inputs, switch = schedule
    jac, f6 = np.zeros((3, mj.nv)), np.zeros(6)
    found, found_at = None, np.nan
    h, mode = mj.opt.timestep, 0
    track = settings.liftoff_duration is not None       # every step's contact counted
    feet.gap = np.zeros(len(ids), dtype=int)

    def down(foot: int) -> bool:
        return _touching(data, ids[foot][0], ids[foot][2])

    for n in range(inputs.shape[1]):
        single = _near_impact(mj, data, ids, feet, settings)
        for i in range(check_every if single or switch or track else 1):
            if switch:
                mujoco.mj_step1(mj, data)
                mode = advance_mode(mode, switch, down)
                data.ctrl[:] = inputs[mode, n]
                mujoco.mj_step2(mj, data)
            else:
                data.ctrl[:] = inputs[0, n]
                mujoco.mj_step(mj, data, nstep=1 if single or track else check_every)
            if track:
                feet.gap[:] = [0 if down(f) else feet.gap[f] + 1 for f in range(len(ids))]
            if (switch or track) and not single and i < check_every - 1:
                continue
            label = _foot_events(mj, data, settings, ids, feet, jac, f6,
                                 h if single else h * check_every)
            if label is not None and found is None:
                found, found_at = label, data.time
                if stop:
                    return found, found_at
    if found is None and np.isnan(feet.touch).any():
        return "missed_touchdown", data.time
    return found, found_at


def switch_times_error(plan, p: Optional[np.ndarray] = None,
                       settings: ContactSettings = CONTACT_SETTINGS) -> np.ndarray:
    """MuJoCo's touchdown times minus the project's accurate replay's, at nominal p."""
    from sqp_robust.compiled.model import load_model
    from sqp_robust.replays.engine import replay
    from sqp_robust.replays.options import IntegratorOptions

    p = np.asarray(pq.NOMINAL_PARAMETERS if p is None else p, dtype=float)
    ours = replay(load_model("planar_quadruped"), plan, p[None], record=False,
                  options=IntegratorOptions()).switch_times[0]
    theirs = replay_in_mujoco(plan, p[None], settings=settings, check_every=1,
                              stop=False).touchdowns[0]
    return theirs - ours

"""MuJoCo's 3-D robot (:mod:`sqp_robust.analysis.mujoco_solo3d`) against the project's 3-D
dynamics (:mod:`sqp_robust.compiled.rigid3d`) before it is trusted (issue 35, item 6).

* :func:`flight_acceleration_error`: q̈ at random states, inputs and parameters, contact off
  (MuJoCo's qacc mapped back to the ZYX-Euler coordinates) — the rigid-body model and the maps;
* :func:`stance_errors`: with feet on the floor and not moving (J_c q̇ = 0), MuJoCo's q̈ and
  contact forces against the KKT solution (:class:`~sqp_robust.compiled.rigid3d.contact.ConstrainedDynamics`).
  MuJoCo's contact is soft: it solves the regularised problem
  min ½ fᵀ(A + R) f + fᵀ(a₀ − a_ref) with R = (1 − d)/d · diag(A) (d the impedance
  ``solimp``), so the constraint's acceleration is −R f, not 0: the errors scale as (1 − d)/d;
* :func:`impact_impulses`: a foot arriving at the floor, the impulse MuJoCo's compliant contact
  gives over a short window against the plastic impact's Λ (gravity off in both, so that the
  window adds no weight; what remains is the O(window) force of the motion after the impact).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from sqp_robust.analysis import mujoco_solo3d as ms


def flight_acceleration_error(robot: ms.MujocoRobot, dynamics, states, inputs,
                              parameters) -> float:
    """max |q̈_MuJoCo − q̈_project| / max(1, |q̈_project|) over (q, q̇) ``states`` (B, 2n),
    ``inputs`` (B, n_u), ``parameters`` (B, n_p); ``dynamics`` a
    :class:`~sqp_robust.compiled.rigid3d.contact.RigidBodyDynamics`."""
    import mujoco

    mj, data = robot.mj, robot.data
    saved = mj.opt.disableflags
    mj.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    n, worst = dynamics.n, 0.0
    try:
        for x, u, p in zip(states, inputs, parameters):
            robot.set_parameters(p)
            robot.set_state(x[:n], x[n:])
            data.ctrl[:] = u
            mujoco.mj_forward(mj, data)
            ours = dynamics.constrained(x[:n], x[n:], u, p).acceleration
            theirs = ms.acceleration_from_mujoco(x[:n], x[n:], data.qacc)
            worst = max(worst, float(np.abs(theirs - ours).max() / max(1.0, np.abs(ours).max())))
    finally:
        mj.opt.disableflags = saved
    return worst


def feet_on_floor(functions, q, contacts: Sequence[int], height: float,
                  iterations: int = 30) -> np.ndarray:
    """q moved (minimum-norm Newton steps) so that the points ``contacts`` are at z = height."""
    q = np.array(q, dtype=float)
    for _ in range(iterations):
        gap = functions.point_positions(q)[list(contacts), 2] - height
        if np.abs(gap).max() < 1e-14:
            break
        J = functions.point_jacobians(q)[list(contacts), 2]
        q -= np.linalg.lstsq(J, gap, rcond=None)[0]
    return q


def still_feet(functions, q, v, contacts: Sequence[int]) -> np.ndarray:
    """v projected onto J_c v = 0 (the feet ``contacts`` not moving)."""
    J = functions.point_jacobians(q)[list(contacts)].reshape(-1, len(q))
    return v - np.linalg.pinv(J) @ (J @ v)


def _contact_forces_world(robot: ms.MujocoRobot, contacts: Sequence[int]) -> np.ndarray:
    """The floor's force on each foot of ``contacts`` (world axes), (k, 3); NaN if absent."""
    import mujoco

    mj, data = robot.mj, robot.data
    out = np.full((len(contacts), 3), np.nan)
    f6 = np.zeros(6)
    for i, c in enumerate(data.contact[:data.ncon]):
        pair = {c.geom1, c.geom2}
        for k, point in enumerate(contacts):
            if pair == {robot.feet[point], robot.floor}:
                mujoco.mj_contactForce(mj, data, i, f6)
                world = c.frame.reshape(3, 3).T @ f6[:3]
                out[k] = world if c.geom2 == robot.feet[point] else -world
    return out


def stance_errors(robot: ms.MujocoRobot, dynamics, states, inputs, parameters,
                  contacts: Sequence[int], height_index: int) -> tuple[float, float]:
    """(q̈ error, force error), each max |MuJoCo − project| / max(1, |project|), with the
    ``contacts`` held (states already on the floor, feet still; the floor at parameter
    ``height_index``); the foot spheres 1e-12 m into the floor (so MuJoCo finds the contact)."""
    import mujoco

    mj, data = robot.mj, robot.data
    n, acc_err, force_err = dynamics.n, 0.0, 0.0
    for x, u, p in zip(states, inputs, parameters):
        shifted = np.array(p, dtype=float)
        shifted[height_index] += 1e-12
        robot.set_parameters(shifted)
        robot.set_state(x[:n], x[n:])
        data.ctrl[:] = u
        mujoco.mj_forward(mj, data)
        ours = dynamics.constrained(x[:n], x[n:], u, p, contacts)
        theirs = ms.acceleration_from_mujoco(x[:n], x[n:], data.qacc)
        acc_err = max(acc_err, float(np.abs(theirs - ours.acceleration).max()
                                     / max(1.0, np.abs(ours.acceleration).max())))
        forces = _contact_forces_world(robot, contacts).reshape(-1)
        force_err = max(force_err, float(np.abs(forces - ours.forces).max()
                                         / max(1.0, np.abs(ours.forces).max())))
    return acc_err, force_err


def impact_impulses(robot: ms.MujocoRobot, q, v, p, contacts: Sequence[int],
                    window: float) -> np.ndarray:
    """The impulse (world axes, (k, 3)) of the floor on each foot of ``contacts`` over
    ``window`` seconds from (q, q̇) (the feet at the floor, arriving), gravity and inputs off."""
    import mujoco

    mj, data = robot.mj, robot.data
    saved = mj.opt.gravity.copy()
    mj.opt.gravity[:] = 0.0
    try:
        robot.set_parameters(p)
        mujoco.mj_resetData(mj, data)
        robot.set_state(q, v)
        data.ctrl[:] = 0.0
        mujoco.mj_forward(mj, data)
        impulse = np.zeros((len(contacts), 3))
        h = mj.opt.timestep
        for _ in range(int(round(window / h))):
            mujoco.mj_step(mj, data)
            impulse += np.nan_to_num(_contact_forces_world(robot, contacts)) * h
    finally:
        mj.opt.gravity[:] = saved
    return impulse


def model_flight_error(model, robot: ms.MujocoRobot, states, inputs, parameters,
                       mode: str = "flight") -> float:
    """:func:`flight_acceleration_error` against a compiled model's contact-free mode
    ``mode`` (its joint law included: MuJoCo's actuators must carry the same
    :class:`~sqp_robust.analysis.mujoco_solo3d.JointLaw`), all samples in one batched call."""
    import mujoco

    mj, data = robot.mj, robot.data
    X, U, P = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (states, inputs, parameters))
    n = X.shape[1] // 2
    ours = model.mode(mode).dynamics(model.stack(X, U, P, 0.0))[0].value[:, n:]
    saved = mj.opt.disableflags
    mj.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    worst = 0.0
    try:
        for x, u, p, a in zip(X, U, P, ours):
            robot.set_parameters(p)
            robot.set_state(x[:n], x[n:])
            data.ctrl[:] = u
            mujoco.mj_forward(mj, data)
            theirs = ms.acceleration_from_mujoco(x[:n], x[n:], data.qacc)
            worst = max(worst, float(np.abs(theirs - a).max() / max(1.0, np.abs(a).max())))
    finally:
        mj.opt.disableflags = saved
    return worst

"""What a 3-D snapshot of a floating-base URDF robot draws, computed here (the plotting
layer draws only; issue 35, item 7): every link frame's world position by forward
kinematics in NumPy, straight from the :class:`~sqp_robust.model.urdf.UrdfRobot` (the base at
(x, y, z) with R = R_z(ψ) R_y(θ) R_x(φ), each joint's origin then its motion about / along
its axis) — a formulation independent of the generated 3-D dynamics it is tested against —
and, per snapshot, the segments between each link's frame origin and its parent's (but the
base's, drawn as a box), the feet
and the base box's corners.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from sqp_robust.model.urdf import UrdfRobot, axis_rotation


def rotation_zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """R = R_z(ψ) R_y(θ) R_x(φ)."""
    return axis_rotation((0, 0, 1), yaw) @ axis_rotation((0, 1, 0), pitch) @ \
        axis_rotation((1, 0, 0), roll)


def link_poses(robot: UrdfRobot, q: Sequence[float]) -> dict:
    """{link: (position (3,), rotation (3, 3))} in the world for the floating-base
    configuration q = (x, y, z, ψ, θ, φ, movable joints in the URDF's tree order)."""
    q = np.asarray(q, dtype=float)
    poses = {robot.root: (q[:3].copy(), rotation_zyx(*q[3:6]))}
    k = 6
    for joint in robot.tree_order():
        position, rotation = poses[joint.parent]
        position = position + rotation @ np.asarray(joint.xyz, dtype=float)
        rotation = rotation @ np.asarray(joint.rotation, dtype=float)
        if joint.movable:
            if joint.type == "prismatic":
                position = position + rotation @ (np.asarray(joint.axis, dtype=float) * q[k])
            else:
                rotation = rotation @ axis_rotation(joint.axis, q[k])
            k += 1
        poses[joint.child] = (position, rotation)
    return poses


@dataclass(frozen=True)
class Snapshot3d:
    """One drawn instant: time, segments (m, 2, 3) between link origins (not the base's), feet (k, 3), the
    base box's 8 corners (8, 3)."""

    time: float
    segments: np.ndarray
    feet: np.ndarray
    box: np.ndarray


def snapshot(robot: UrdfRobot, q, time: float, feet: Sequence[str],
             box: tuple[float, float, float] = (0.39, 0.16, 0.05)) -> Snapshot3d:
    """The :class:`Snapshot3d` of configuration ``q`` (the base box's full sizes ``box``, m)."""
    poses = link_poses(robot, q)
    segments = np.array([[poses[j.parent][0], poses[j.child][0]] for j in robot.tree_order()
                         if j.parent != robot.root])      # the base is the box
    centre, rotation = poses[robot.root]
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = centre + (signs * np.asarray(box) / 2) @ rotation.T
    return Snapshot3d(float(time), segments, np.array([poses[f][0] for f in feet]), corners)


def snapshots_of(robot: UrdfRobot, times, states, feet: Sequence[str], count: int = 5
                 ) -> list[Snapshot3d]:
    """``count`` snapshots evenly spread over a trajectory (times (N,), states (N, ≥ n_q))."""
    times, states = np.asarray(times, dtype=float), np.asarray(states, dtype=float)
    picks = np.unique(np.linspace(0, len(times) - 1, count).round().astype(int))
    return [snapshot(robot, states[i], times[i], feet) for i in picks]


def result_trajectory(result: dict) -> tuple[np.ndarray, np.ndarray]:
    """(times, states) of a plan result's JSON (its modes' ``t`` and ``x`` concatenated)."""
    t = np.concatenate([np.asarray(m["t"], dtype=float) for m in result["modes"]])
    x = np.concatenate([np.asarray(m["x"], dtype=float) for m in result["modes"]])
    return t, x


def replay_trajectory(replay, sample: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(times, states) of one sample of a recorded replay (``replay(..., record=True)``): its
    planned modes' sub-step points where the sample is in that mode, in time order."""
    times, states = [], []
    for record in replay.modes:
        inside = np.asarray(record.in_mode)[sample].reshape(-1)
        times.append(np.asarray(record.t).reshape(-1)[inside])
        states.append(np.asarray(record.x)[sample].reshape(-1, record.x.shape[-1])[inside])
    t, x = np.concatenate(times), np.concatenate(states)
    order = np.argsort(t, kind="stable")
    return t[order], x[order]

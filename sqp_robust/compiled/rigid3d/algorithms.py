"""Recursive rigid-body algorithms traced on a :class:`~sqp_robust.compiled.rigid3d.tape.Tape`.

Featherstone's algorithms (Rigid Body Dynamics Algorithms, 2008) in body coordinates, spatial
vectors as pairs of 3-vectors — a motion (ω, v_O), a force (n_O, f) about the body origin O:

* :func:`inverse_dynamics` (RNEA, ch. 5): v_i = X_i v_λ + S_i q̇_i,
  a_i = X_i a_λ + S_i q̈_i + v_i × S_i q̇_i (a_0 = −g: gravity as an upward acceleration),
  f_i = I_i a_i + v_i ×* I_i v_i, then τ_i = S_iᵀ f_i and f_λ += X_iᵀ f_i leaf to root:
  τ = M(q) q̈ + h(q, q̇) (the bias forces h: Coriolis, centrifugal and gravity);
* :func:`mass_matrix` (CRBA, ch. 6): composite inertias I^c_λ += X_iᵀ I^c_i X_i, then
  M_ii = S_iᵀ I^c_i S_i and M_ij = S_jᵀ X…ᵀ I^c_i S_i up the chain;
* :func:`frame_points`: world positions of points fixed in link frames, their world-aligned
  linear Jacobians J (columns (R_j s_j) × (p − o_j) for a revolute joint j, R_j s_j for a
  prismatic one) and classical accelerations J q̈ + J̇ q̇ (from the spatial acceleration
  without gravity: a_O + ω̇ × r + ω × (v_O + ω × r), rotated to the world).

Every intermediate is a tape assignment, so the generated code has the cost of the algorithm,
O(n·depth), not of its expanded result.
"""

from __future__ import annotations

from typing import Sequence

import sympy as sp

from sqp_robust.compiled.rigid3d.tape import Tape
from sqp_robust.compiled.rigid3d.tree import RigidTree


def _cross(t: Tape, a, b) -> list:
    return t.vector([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _add(t: Tape, *vectors) -> list:
    return t.vector([sum(v[k] for v in vectors) for k in range(3)])


def _apply(t: Tape, R, x) -> list:
    return t.vector([sum(R[i][k] * x[k] for k in range(3)) for i in range(3)])


def _apply_t(t: Tape, R, x) -> list:
    return t.vector([sum(R[k][i] * x[k] for k in range(3)) for i in range(3)])


def _matmul(t: Tape, A, B) -> list:
    return [t.vector([sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)])
            for i in range(3)]


def _scale(t: Tape, x, s) -> list:
    return t.vector([s * x[k] for k in range(3)])


def joint_transforms(tree: RigidTree, t: Tape, q: Sequence) -> list[tuple[list, list]]:
    """Per body, (R_i, r_i): its frame's rotation and origin in its parent's frame."""
    out = []
    for body, qi in zip(tree.bodies, q):
        E = [[body.rotation[i, j] for j in range(3)] for i in range(3)]
        r = [body.xyz[k] for k in range(3)]
        axis = [body.axis[k] for k in range(3)]
        if body.kind == "revolute":
            c, s = t.let(sp.cos(qi)), t.let(sp.sin(qi))
            k = [[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]
            k2 = [[sum(k[i][m] * k[m][j] for m in range(3)) for j in range(3)] for i in range(3)]
            one_c = t.let(1 - c)
            rot = [[t.let(int(i == j) + s * k[i][j] + one_c * k2[i][j]) for j in range(3)]
                   for i in range(3)]
            out.append((_matmul(t, E, rot), t.vector(r)))
        else:
            moved = [r[i] + sum(E[i][m] * axis[m] for m in range(3)) * qi for i in range(3)]
            out.append(([t.vector(row) for row in E], t.vector(moved)))
    return out


def _motion_subspace(body) -> tuple[list, list]:
    axis = [body.axis[k] for k in range(3)]
    zero = [0, 0, 0]
    return (axis, zero) if body.kind == "revolute" else (zero, axis)


def _transform_motion(t: Tape, R, r, w, vo) -> tuple[list, list]:
    """X m: a motion (w, vo) in the parent frame, expressed in the child frame at its origin."""
    return _apply_t(t, R, w), _apply_t(t, R, _add(t, vo, _cross(t, w, r)))


def _transform_force_up(t: Tape, R, r, n, f) -> tuple[list, list]:
    """Xᵀ f: a force (n, f) in the child frame, expressed in the parent frame at its origin."""
    fp = _apply(t, R, f)
    return _add(t, _apply(t, R, n), _cross(t, r, fp)), fp


def velocities_accelerations(tree: RigidTree, t: Tape, X, qd, qdd, gravity: float):
    """Per body, the spatial velocity (ω, v_O) and acceleration (ω̇, a_O) in its frame."""
    vel, acc = [], []
    for i, body in enumerate(tree.bodies):
        sw, sv = _motion_subspace(body)
        R, r = X[i]
        if body.parent < 0:
            w0 = v0 = dw0 = [0, 0, 0]
            dv0 = [0, 0, gravity]
        else:
            (w0, v0), (dw0, dv0) = vel[body.parent], acc[body.parent]
        w, vo = _transform_motion(t, R, r, w0, v0)
        dw, dvo = _transform_motion(t, R, r, dw0, dv0)
        w = _add(t, w, _scale(t, sw, qd[i]))
        vo = _add(t, vo, _scale(t, sv, qd[i]))
        mw, mv = _scale(t, sw, qd[i]), _scale(t, sv, qd[i])
        dw = _add(t, dw, _scale(t, sw, qdd[i]), _cross(t, w, mw))
        dvo = _add(t, dvo, _scale(t, sv, qdd[i]), _cross(t, vo, mw), _cross(t, w, mv))
        vel.append((w, vo))
        acc.append((dw, dvo))
    return vel, acc


def _inertia_times(t: Tape, body, w, vo) -> tuple[list, list]:
    """I m of a motion (w, vo): (I_O w + h × vo, m vo − h × w)."""
    h = [body.moment[k] for k in range(3)]
    inertia = [[body.inertia[i, j] for j in range(3)] for i in range(3)]
    n = _add(t, _apply(t, inertia, w), _cross(t, h, vo))
    f = t.vector([body.mass * vo[k] - c for k, c in enumerate(_cross(t, h, w))])
    return n, f


def inverse_dynamics(tree: RigidTree, t: Tape, q, qd, qdd) -> list:
    """τ = M(q) q̈ + h(q, q̇) by the recursive Newton–Euler algorithm."""
    X = joint_transforms(tree, t, q)
    vel, acc = velocities_accelerations(tree, t, X, qd, qdd, tree.gravity)
    forces = []
    for i, body in enumerate(tree.bodies):
        n1, f1 = _inertia_times(t, body, *acc[i])
        n2, f2 = _inertia_times(t, body, *vel[i])
        w, vo = vel[i]
        n = _add(t, n1, _cross(t, w, n2), _cross(t, vo, f2))
        forces.append([n, _add(t, f1, _cross(t, w, f2))])
    tau = [0] * tree.n
    for i in reversed(range(tree.n)):
        body = tree.bodies[i]
        sw, sv = _motion_subspace(body)
        n, f = forces[i]
        tau[i] = t.let(sum(sw[k] * n[k] + sv[k] * f[k] for k in range(3)))
        if body.parent >= 0:
            pn, pf = _transform_force_up(t, *X[i], n, f)
            parent = forces[body.parent]
            parent[0], parent[1] = _add(t, parent[0], pn), _add(t, parent[1], pf)
    return tau


def _composite_up(t: Tape, R, r, mass, h, inertia):
    """A composite inertia (m, h, I_O) of a child, expressed in the parent frame."""
    rh = _apply(t, R, h)
    hp = _add(t, rh, _scale(t, r, mass))
    rot = _matmul(t, _matmul(t, R, inertia), [[R[j][i] for j in range(3)] for i in range(3)])
    sr = [[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]]
    srh = [[0, -rh[2], rh[1]], [rh[2], 0, -rh[0]], [-rh[1], rh[0], 0]]
    out = [[t.let(rot[i][j] - mass * sum(sr[i][k] * sr[k][j] for k in range(3))
                  - sum(sr[i][k] * srh[k][j] + srh[i][k] * sr[k][j] for k in range(3)))
            for j in range(3)] for i in range(3)]
    return hp, out


def mass_matrix(tree: RigidTree, t: Tape, q) -> list[list]:
    """M(q) by the composite-rigid-body algorithm (symmetric, both triangles filled)."""
    X = joint_transforms(tree, t, q)
    comp = [[b.mass, [b.moment[k] for k in range(3)],
             [[b.inertia[i, j] for j in range(3)] for i in range(3)]] for b in tree.bodies]
    for i in reversed(range(tree.n)):
        parent = tree.bodies[i].parent
        if parent >= 0:
            hp, ip = _composite_up(t, *X[i], *comp[i])
            m0, h0, i0 = comp[parent]
            comp[parent] = [t.let(m0 + comp[i][0]), _add(t, h0, hp),
                            [[t.let(i0[a][b] + ip[a][b]) for b in range(3)] for a in range(3)]]
    M = [[0] * tree.n for _ in range(tree.n)]
    for i, body in enumerate(tree.bodies):
        sw, sv = _motion_subspace(body)
        n, f = _inertia_times(t, _Composite(*comp[i]), sw, sv)
        j = i
        while j >= 0:
            swj, svj = _motion_subspace(tree.bodies[j])
            M[i][j] = M[j][i] = t.let(sum(swj[k] * n[k] + svj[k] * f[k] for k in range(3)))
            if tree.bodies[j].parent < 0:
                break
            n, f = _transform_force_up(t, *X[j], n, f)
            j = tree.bodies[j].parent
    return M


class _Composite:
    """A composite spatial inertia with a body's attribute names (for :func:`_inertia_times`)."""

    def __init__(self, mass, moment, inertia):
        self.mass, self.moment = mass, sp.Matrix(moment)
        self.inertia = sp.Matrix(inertia)


def world_poses(tree: RigidTree, t: Tape, X) -> list[tuple[list, list]]:
    """Per body, its frame's rotation and origin in the world."""
    poses = []
    for i, body in enumerate(tree.bodies):
        R, r = X[i]
        if body.parent < 0:
            poses.append((R, r))
        else:
            Rp, rp = poses[body.parent]
            poses.append((_matmul(t, Rp, R), _add(t, rp, _apply(t, Rp, r))))
    return poses


def frame_points(tree: RigidTree, t: Tape, q, qd, qdd, points: Sequence[tuple[str, tuple]]):
    """Per (link, offset in the link frame): world position p, Jacobian J (3 × n, as rows of
    lists) and classical acceleration J q̈ + J̇ q̇ of the point."""
    X = joint_transforms(tree, t, q)
    poses = world_poses(tree, t, X)
    vel, acc = velocities_accelerations(tree, t, X, qd, qdd, 0)
    out = []
    for link, offset in points:
        frame = tree.frames[link]
        local = _add(t, _apply(t, [[frame.rotation[i, j] for j in range(3)] for i in range(3)],
                               list(offset)), [frame.xyz[k] for k in range(3)])
        if frame.body < 0:
            out.append((local, [[0] * tree.n for _ in range(3)], [0, 0, 0]))
            continue
        Rb, rb = poses[frame.body]
        p = _add(t, rb, _apply(t, Rb, local))
        J = [[0] * tree.n for _ in range(3)]
        for j in tree.ancestors(frame.body):
            Rj, rj = poses[j]
            s = _apply(t, Rj, [tree.bodies[j].axis[k] for k in range(3)])
            col = s if tree.bodies[j].kind == "prismatic" else _cross(
                t, s, _add(t, p, _scale(t, rj, -1)))
            for k in range(3):
                J[k][j] = col[k]
        (w, vo), (dw, dvo) = vel[frame.body], acc[frame.body]
        v_point = _add(t, vo, _cross(t, w, local))
        a_local = _add(t, dvo, _cross(t, dw, local), _cross(t, w, v_point))
        out.append((p, J, _apply(t, Rb, a_local)))
    return out

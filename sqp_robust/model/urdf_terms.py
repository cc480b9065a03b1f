"""The symbolic pieces of :mod:`sqp_robust.model.urdf_planar`: planar vectors, rigid bodies, and
M(q, p), g(q, p), h(q, q̇, p) from them (docs/urdf.md).

A *planar vector* is a dict {(ψ, kind): c} standing for Σ c·e(ψ) (kind 0) or c·e⊥(ψ) (kind 1)
with e(ψ) = (cos ψ, sin ψ), e⊥(ψ) = (−sin ψ, cos ψ) in the x–z plane, ψ linear in q.  Link
positions are such sums, their derivatives stay such sums, and the dot product of two of them
is Σ c c' cos/sin(ψ − ψ') — so the mass matrix comes out in that compact form, never as an
expanded product of rotation matrices.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import sympy as sp


def number(value) -> sp.Expr:
    return sp.Float(float(value)) if isinstance(value, (float, int, np.floating)) else value


# -- planar vectors: {(angle ψ, kind): coefficient}, kind 0 is e(ψ), kind 1 is e⊥(ψ) ---------
def add_term(vec: dict, angle, kind: int, coef) -> None:
    key = (angle, kind)
    vec[key] = vec.get(key, 0) + coef


def rotated(angle, v) -> dict:
    """R(ψ) v for a constant 2-vector v = (v_x, v_z): v_x e(ψ) + v_z e⊥(ψ)."""
    out: dict = {}
    for kind, c in enumerate(v):
        if c != 0:
            add_term(out, angle, kind, c)
    return out


def vector_sum(*vectors: dict) -> dict:
    out: dict = {}
    for vec in vectors:
        for (angle, kind), c in vec.items():
            add_term(out, angle, kind, c)
    return out


def derivative(vec: dict, s: sp.Symbol) -> dict:
    """∂/∂s: d e(ψ)/dψ = e⊥(ψ), d e⊥(ψ)/dψ = −e(ψ)."""
    out: dict = {}
    for (angle, kind), c in vec.items():
        dc = sp.diff(c, s)
        if dc != 0:
            add_term(out, angle, kind, dc)
        da = sp.diff(angle, s)
        if da != 0:
            add_term(out, angle, 1 - kind, c * da * (1 if kind == 0 else -1))
    return out


def dot(u: dict, v: dict):
    """u·v from e(a)·e(b) = e⊥(a)·e⊥(b) = cos(a − b), e(a)·e⊥(b) = −e⊥(a)·e(b) = sin(a − b)."""
    total = sp.Integer(0)
    for (a, ka), ca in u.items():
        for (b, kb), cb in v.items():
            d = a - b
            trig = sp.cos(d) if ka == kb else (sp.sin(d) if ka == 0 else -sp.sin(d))
            total += ca * cb * trig
    return total


def xz(vec: dict) -> sp.Matrix:
    x = sum((c * (sp.cos(a) if k == 0 else -sp.sin(a)) for (a, k), c in vec.items()),
            sp.Integer(0))
    z = sum((c * (sp.sin(a) if k == 0 else sp.cos(a)) for (a, k), c in vec.items()),
            sp.Integer(0))
    return sp.Matrix([x, z])


@dataclass(frozen=True)
class RigidBody:
    pitch: sp.Expr
    origin: dict
    mass: sp.Expr
    moment: tuple           # h = Σ m_i c_i (x, z), rotated by ψ
    inertia: sp.Expr        # J about the body origin, lateral axis


def rigid_bodies(poses: dict, items: dict, nominal: list, symbols: list) -> list[RigidBody]:
    """Mass, first moment and inertia of every rigid body about its origin (parallel axes)."""
    totals: dict[str, list] = {}
    for link, pose in poses.items():
        total = totals.setdefault(pose.body, [sp.Integer(0), sp.Integer(0), sp.Integer(0),
                                              sp.Integer(0)])
        for mass, com, inertia, inertia_symbol in items[link]:
            rotated = [sum(number(pose.rotation[r, c]) * com[c] for c in range(3))
                       for r in range(3)]
            cx, cz = number(pose.offset[0]) + rotated[0], number(pose.offset[1]) + rotated[2]
            lateral = float((pose.rotation @ inertia @ pose.rotation.T)[1, 1])
            if inertia_symbol is not None:
                k = symbols.index(inertia_symbol)
                nominal[k] = lateral if nominal[k] is None else nominal[k]
                lateral = inertia_symbol
            total[0] += mass
            total[1] += mass * cx
            total[2] += mass * cz
            total[3] += number(lateral) + mass * (cx ** 2 + cz ** 2)
    return [RigidBody(poses[b].pitch, poses[b].origin, sp.expand(v[0]),
                  (sp.expand(v[1]), sp.expand(v[2])), sp.expand(v[3]))
            for b, v in totals.items()]


def mass_matrix_of(bodies: list[RigidBody], q: Sequence[sp.Symbol]) -> sp.Matrix:
    """M_ij = Σ_b m Jᵢ·Jⱼ + ωᵢ Jⱼ·H + ωⱼ Jᵢ·H + J ωᵢωⱼ, H = R(ψ)h⊥ = −h_z e(ψ) + h_x e⊥(ψ)."""
    n = len(q)
    mass = sp.zeros(n, n)
    for body in bodies:
        cols = [derivative(body.origin, qi) for qi in q]
        omega = [sp.diff(body.pitch, qi) for qi in q]
        hx, hz = body.moment
        moment = vector_sum(rotated(body.pitch, (-hz, hx)))
        along = [dot(c, moment) for c in cols]
        for i in range(n):
            for j in range(i, n):
                entry = body.mass * dot(cols[i], cols[j]) if body.mass != 0 else 0
                entry += omega[i] * along[j] + omega[j] * along[i]
                entry += body.inertia * omega[i] * omega[j]
                mass[i, j] += entry
    for i in range(n):
        for j in range(i, n):
            mass[i, j] = sp.expand(mass[i, j])
            mass[j, i] = mass[i, j]
    return mass


def gravity_of(bodies: list[RigidBody], q, g: float) -> sp.Matrix:
    """g(q) = ∂V/∂q, V = g Σ_b (m z_b + (R(ψ)h)_z)."""
    potential = sp.Integer(0)
    for body in bodies:
        lever = xz(rotated(body.pitch, body.moment))[1]
        potential += sp.Float(g) * (body.mass * xz(body.origin)[1] + lever)
    return sp.Matrix([sp.expand(sp.diff(potential, qi)) for qi in q])


def coriolis_of(mass: sp.Matrix, q, qd) -> sp.Matrix:
    """h_i = Σ_jk (∂M_ij/∂q_k − ½ ∂M_jk/∂q_i) q̇_j q̇_k (Christoffel symbols of M)."""
    qd = sp.Matrix(qd)
    dm = [mass.diff(qk) for qk in q]
    mdot = sum((dm[k] * qd[k] for k in range(len(q))), sp.zeros(*mass.shape))
    first = mdot * qd
    return sp.Matrix([sp.expand(first[i] - (qd.T * dm[i] * qd)[0] / 2) for i in range(len(q))])

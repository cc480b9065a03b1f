"""Print a Lagrangian mode's contact dynamics as one straight-line point function.

The contact KKT system of :mod:`sqp_robust.compiled.model`,

    [[M, −Jᵀ], [J, 0]] (q̈, λ) = (Q, −J̇q̇),

is solved the way rigid-body codes solve it for a positive definite M (Featherstone's
LTL factorisation, Pinocchio's constrained dynamics): M = L D Lᵀ (unit lower L, diagonal D)
in a fill-reducing order, the Schur complement

    S = J M⁻¹ Jᵀ = Yᵀ D⁻¹ Y,   Y = L⁻¹ Jᵀ,

factored the same way, and

    λ = S⁻¹ (−J̇q̇ − Yᵀ D⁻¹ L⁻¹ Q),   q̈ = L⁻ᵀ D⁻¹ (L⁻¹ Q + Y λ).

The sparsity of M and J is known symbolically, so the printed code computes only entries
that are not structurally zero: for the planar quadruped's arrow-shaped mass matrix a few
dozen multiplications instead of a pivoted 11 × 11 elimination.  There is no pivoting: for
a positive definite matrix LDLᵀ is backward stable in any symmetric order.  So the
function's last output is 1.0 when every pivot of D and D_S was positive and not
cancelled to below 1e-12 of the diagonal entry it started from (M and S safely positive
definite, so the answer is the KKT system's), and 0.0 otherwise — a non-physical parameter,
a rank-deficient J, a non-finite input — and the caller then solves with pivoting
(:func:`sqp_robust.kernels._point.rates`).
"""

from __future__ import annotations

from typing import Optional

import sympy as sp

from .printer import _body

PIVOT_RATIO = 1e-12     # a pivot below this fraction of its starting diagonal: pivot instead


def elimination_order(n: int, edges: set) -> list[int]:
    """A minimum-degree elimination order of the graph on 0..n-1 with ``edges`` {(i, j)}
    (the off-diagonal non-zeros of a symmetric matrix); ties go to the lower index."""
    adjacent = {i: set() for i in range(n)}
    for i, j in edges:
        if i != j:
            adjacent[i].add(j)
            adjacent[j].add(i)
    order = []
    while adjacent:
        k = min(adjacent, key=lambda i: (len(adjacent[i]), i))
        order.append(k)
        neighbours = adjacent.pop(k)
        for a in neighbours:
            adjacent[a] |= neighbours - {a}
            adjacent[a].discard(k)
    return order


class _Program:
    """Straight-line code built one assignment at a time (values are local names or
    literals; ``None`` is a structural zero)."""

    def __init__(self, prefix: str):
        self.lines: list[str] = []
        self._prefix = prefix
        self._count = 0

    def let(self, text: str) -> str:
        name = f"{self._prefix}{self._count}"
        self._count += 1
        self.lines.append(f"    {name} = {text}")
        return name

    def subtract(self, base: Optional[str], terms: list[str]) -> Optional[str]:
        """base − Σ terms (each a printed product), or base itself when there are none."""
        if not terms:
            return base
        total = " + ".join(terms)
        return self.let(f"{base} - ({total})" if base is not None else f"-({total})")

    def add(self, base: Optional[str], terms: list[str]) -> Optional[str]:
        """base + Σ terms, or base itself when there are none."""
        if not terms:
            return base
        return self.let(" + ".join(([base] if base is not None else []) + terms))


class _StructurallySingular(Exception):
    """A pivot that is a non-positive constant: no positive definite factorisation exists."""


def _times(a: str, b: str) -> str:
    """The printed product a·b, without a unit factor."""
    if a in ("1", "1.0"):
        return b
    return a if b in ("1", "1.0") else f"{a} * {b}"


def _ldl(prog: _Program, lower: dict, n: int):
    """Right-looking LDLᵀ of the symmetric n × n matrix whose lower triangle is ``lower``
    {(i, j): value, i ≥ j}, filling in as it goes → (L {(i, k): value}, pivot checks,
    inverses).  A pivot passes its check when it is above PIVOT_RATIO times the diagonal
    entry it started from: positive, and not lost to cancellation (a singular matrix)."""
    a = dict(lower)
    L, checks, inverses = {}, [], []
    for k in range(n):
        pivot = a.get((k, k)) or "0.0"
        start = lower.get((k, k)) or "0.0"
        if _is_number(pivot) and float(pivot) <= 0.0:
            raise _StructurallySingular(k)
        if pivot == start:
            if not (_is_number(pivot) and float(pivot) > 0.0):
                checks.append(f"{pivot} > 0.0")
        else:
            checks.append(f"{pivot} > {PIVOT_RATIO!r} * {start}")
        inverses.append(prog.let(f"1.0 / {pivot}"))
        column = [i for i in range(k + 1, n) if a.get((i, k)) is not None]
        for i in column:
            L[i, k] = prog.let(_times(a[i, k], inverses[k]))
        for position, i in enumerate(column):
            for j in column[:position + 1]:          # k < j ≤ i
                a[i, j] = prog.subtract(a.get((i, j)), [_times(L[i, k], a[j, k])])
    return L, checks, inverses


def _forward(prog: _Program, L: dict, v: list) -> list:
    """L⁻¹ v for unit lower L."""
    y = list(v)
    for i in range(len(y)):
        y[i] = prog.subtract(y[i], [_times(L[i, k], y[k]) for k in range(i)
                                    if (i, k) in L and y[k] is not None])
    return y


def _backward(prog: _Program, L: dict, v: list) -> list:
    """L⁻ᵀ v for unit lower L."""
    n = len(v)
    x = list(v)
    for i in range(n - 1, -1, -1):
        x[i] = prog.subtract(x[i], [_times(L[k, i], x[k]) for k in range(i + 1, n)
                                    if (k, i) in L and x[k] is not None])
    return x


def _scale(prog: _Program, v: list, inverses: list) -> list:
    """D⁻¹ v."""
    return [None if value is None else prog.let(_times(value, inverse))
            for value, inverse in zip(v, inverses)]


def _dot(prog: _Program, a: list, b: list) -> Optional[str]:
    terms = [_times(x, y) for x, y in zip(a, b) if x is not None and y is not None]
    return prog.let(" + ".join(terms)) if terms else None


def _is_symmetric(M: sp.Matrix) -> bool:
    n = M.shape[0]
    return all(M[i, j] == M[j, i] or sp.simplify(M[i, j] - M[j, i]) == 0
               for i in range(n) for j in range(i))


def print_dynamics_point(name: str, mode: str, args: list, mass: sp.Matrix,
                         forces: sp.Matrix, jacobian: Optional[sp.Matrix],
                         bias: Optional[sp.Matrix], forces_only: bool = False) -> Optional[str]:
    """``name(y, out)``: out = (q̈ (n_q), λ (n_λ), 1.0 or 0.0) at one point y (module
    docstring), or None when M is not symmetric as printed or the system is structurally
    singular (a constant pivot ≤ 0; the caller then always solves with pivoting).  ``forces_only``: λ and the flag alone, at the same places of out (the
    constraints need no q̈; the last back substitution is left out)."""
    mass, forces = sp.Matrix(mass), sp.Matrix(forces)
    n = mass.shape[0]
    if not _is_symmetric(mass):
        return None
    m = 0 if jacobian is None else jacobian.shape[0]
    order = elimination_order(n, {(i, j) for i in range(n) for j in range(i)
                                  if mass[i, j] != 0})
    # the non-zero entries, in the elimination order, with one CSE over all of them
    slots, entries = [], []
    for a in range(n):
        for b in range(a + 1):
            if mass[order[a], order[b]] != 0:
                slots.append(("M", a, b))
                entries.append(((len(entries),), mass[order[a], order[b]]))
    for a in range(n):
        if forces[order[a]] != 0:
            slots.append(("Q", a, 0))
            entries.append(((len(entries),), forces[order[a]]))
    for r in range(m):
        for a in range(n):
            if jacobian[r, order[a]] != 0:
                slots.append(("J", r, a))
                entries.append(((len(entries),), jacobian[r, order[a]]))
        if bias[r] != 0:
            slots.append(("b", r, 0))
            entries.append(((len(entries),), bias[r]))
    body, texts = _body(args, entries, "")
    prog = _Program("_s")
    lower, Q, J, b = {}, [None] * n, [[None] * n for _ in range(m)], [None] * m
    for (kind, i, j), text in zip(slots, texts):
        value = text if _is_literal(text) else prog.let(text)
        if kind == "M":
            lower[i, j] = value
        elif kind == "Q":
            Q[i] = value
        elif kind == "J":
            J[i][j] = value
        else:
            b[i] = value

    try:
        return _print_solve(name, mode, n, m, order, body, prog, lower, Q, J, b, forces_only)
    except _StructurallySingular:
        return None          # e.g. a contact direction no coordinate moves: always pivoted


def _print_solve(name, mode, n, m, order, body, prog, lower, Q, J, b, forces_only):
    """The function text: ``body`` (arguments, CSE), ``prog`` (the entries' locals) and the
    elimination of the module docstring on the entries M (``lower``), Q, J, b."""
    L, checks, inverses = _ldl(prog, lower, n)
    z = _forward(prog, L, Q)                               # L⁻¹ Q
    w = _scale(prog, z, inverses)                          # D⁻¹ L⁻¹ Q
    lam = []
    if m:
        Y = [_forward(prog, L, J[r]) for r in range(m)]    # columns of L⁻¹ Jᵀ
        Yd = [_scale(prog, Y[r], inverses) for r in range(m)]
        schur = {(r, s): _dot(prog, Y[r], Yd[s]) for r in range(m) for s in range(r + 1)}
        rhs = []
        for r in range(m):
            projected = _dot(prog, Y[r], w)
            terms = [t for t in (b[r], projected) if t is not None]
            rhs.append(prog.let("-(" + " + ".join(terms) + ")") if terms else None)
        Ls, schur_checks, schur_inverses = _ldl(prog, schur, m)
        lam = _backward(prog, Ls, _scale(prog, _forward(prog, Ls, rhs), schur_inverses))
        checks = checks + schur_checks
        if not forces_only:
            w = [prog.add(w[a], [_times(Yd[r][a], lam[r]) for r in range(m)
                                 if Yd[r][a] is not None and lam[r] is not None])
                 for a in range(n)]
    qdd = [] if forces_only else _backward(prog, L, w)

    what = ("Contact forces λ" if forces_only else "Accelerations q̈ and contact forces λ")
    layout = "(·, λ, 1.0) — q̈'s entries left as they were —" if forces_only else "(q̈, λ, 1.0)"
    lines = [f"def {name}(y, out):",
             f'    """{what} of mode {mode} at one point y, into out ({n + m + 1},):\n'
             f"    {layout}, or 0.0 last where a pivot of the unpivoted LDLᵀ "
             f'solve failed its check."""']
    lines += body + prog.lines
    for a, value in enumerate(qdd):
        lines.append(f"    out[{order[a]}] = {value or '0.0'}")
    for r in range(m):
        lines.append(f"    out[{n + r}] = {lam[r] or '0.0'}")
    lines.append(f"    out[{n + m}] = 1.0 if {' and '.join(checks)} else 0.0" if checks
                 else f"    out[{n + m}] = 1.0")
    return "\n".join(lines) + "\n"


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _is_literal(text: str) -> bool:
    """A number or a name: used as it stands instead of through a local."""
    return _is_number(text) or text.isidentifier()

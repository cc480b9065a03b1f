"""Straight-line programs on SymPy symbols: a recursive algorithm traced without expression swell.

A :class:`Tape` records every non-trivial intermediate of an algorithm (a rotation entry, a
component of a spatial velocity or force) as an assignment ``t_k = f(a, b, ...)`` of a small
expression in earlier symbols and the inputs, and gives back the new symbol ``t_k`` — so the
algorithm's arithmetic is traced operation by operation and never expanded.  Identical
expressions are stored once (hash-consing: the common subexpressions of a recursive
algorithm, which ``sympy.cse`` would find in the expanded expressions, are never duplicated
in the first place), numeric coefficients are kept out of the stored expressions (``-t_k`` and
``2 t_k`` reuse ``t_k``), and SymPy's own simplification of ``0·x`` and ``1·x`` drops the
structural zeros of a URDF (unit axes, identity origins) as the trace runs.

:func:`jacobian` differentiates outputs of the program in forward mode, assignment by
assignment (the chain rule on the recorded program: ∂t_k/∂w = Σ_a ∂f/∂a · ∂a/∂w, each
product again an assignment), keeping only the structurally non-zero entries.  :func:`emit`
prints the assignments an output set needs (dead ones pruned) as one NumPy function, batched
over leading axes like the rest of the generated code.
"""

from __future__ import annotations

from typing import Iterable, Sequence

import sympy as sp
from sympy.printing.numpy import NumPyPrinter


class Tape:
    """The assignments of one traced program, in order (symbols ``t0, t1, ...``)."""

    def __init__(self) -> None:
        self.entries: list[tuple[sp.Symbol, sp.Expr]] = []
        self._memo: dict = {}
        self._index: dict = {}

    def let(self, expr) -> sp.Expr:
        """An atom (symbol or number), or a number times one, with the value of ``expr``."""
        expr = sp.sympify(expr)
        if expr.is_Atom:
            return expr
        coeff, rest = expr.as_coeff_Mul()
        if coeff != 1:
            return coeff * self.let(rest) if not rest.is_Atom else expr
        hit = self._memo.get(expr)
        if hit is None:
            hit = sp.Symbol(f"t{len(self.entries)}")
            self._index[hit] = len(self.entries)
            self.entries.append((hit, expr))
            self._memo[expr] = hit
        return hit

    def vector(self, exprs: Iterable) -> list:
        return [self.let(e) for e in exprs]

    def definition(self, symbol) -> sp.Expr | None:
        i = self._index.get(symbol)
        return None if i is None else self.entries[i][1]

    def __len__(self) -> int:
        return len(self.entries)


def _atoms(expr) -> list:
    """The symbols of a stored value (an atom or a number times one)."""
    return sorted(sp.sympify(expr).free_symbols, key=str)


def jacobian(tape: Tape, outputs: Sequence, wrt: Sequence[sp.Symbol]) -> list[dict]:
    """Per output, {j: ∂output/∂wrt[j]} (tape atoms, structurally non-zero entries only)."""
    return _propagate(tape, outputs, {w: {j: sp.Integer(1)} for j, w in enumerate(wrt)})


def directional(tape: Tape, outputs: Sequence, direction: dict) -> list:
    """Per output, its derivative along ``direction`` ({input symbol: its component, a
    symbol or number}) — one forward-mode tangent, about the cost of the program itself.
    Applied twice (to its own result, with a second direction) it gives the second
    derivative D²f[d₁, d₂]."""
    rows = _propagate(tape, outputs, {w: {0: sp.sympify(d)} for w, d in direction.items()
                                      if d != 0})
    return [row.get(0, sp.Integer(0)) for row in rows]


def _propagate(tape: Tape, outputs: Sequence, seed: dict) -> list[dict]:
    """Forward mode from ``seed`` ({input: {column: derivative}}) to the outputs."""
    derivatives: dict = dict(seed)
    needed = _reachable(tape, outputs)
    for symbol, expr in list(tape.entries):
        if symbol not in needed:
            continue
        total: dict = {}
        for a in expr.free_symbols:
            da = derivatives.get(a)
            if not da:
                continue
            partial = tape.let(sp.diff(expr, a))
            for j, d in da.items():
                total[j] = total.get(j, 0) + partial * d
        derivatives[symbol] = {j: tape.let(v) for j, v in total.items() if v != 0}
    out = []
    for expr in outputs:
        expr = sp.sympify(expr)
        row: dict = {}
        for a in expr.free_symbols:
            for j, d in derivatives.get(a, {}).items():
                row[j] = row.get(j, 0) + sp.diff(expr, a) * d
        out.append({j: tape.let(v) for j, v in row.items() if v != 0})
    return out


def _reachable(tape: Tape, outputs: Iterable) -> set:
    """The tape symbols the outputs depend on (transitively)."""
    seen: set = set()
    stack = [s for e in outputs for s in sp.sympify(e).free_symbols]
    while stack:
        s = stack.pop()
        if s in seen:
            continue
        seen.add(s)
        value = tape.definition(s)
        if value is not None:
            stack.extend(value.free_symbols)
    return seen


class _Printer(NumPyPrinter):
    def _print_Float(self, expr):  # full precision, stable text
        return repr(float(expr))


def emit(tape: Tape, name: str, doc: str, inputs: Sequence[tuple[str, Sequence[sp.Symbol]]],
         outputs: Sequence[tuple[tuple, sp.Expr]], shape: tuple) -> str:
    """A NumPy function ``name(*arrays)`` returning ``(..., *shape)`` (the leading axes of
    the arguments broadcast): ``inputs`` names each argument array and the symbols of its
    last axis; ``outputs`` are (index, value) pairs
    (values absent are zero).  Only the assignments the outputs need are printed."""
    printer = _Printer({"fully_qualified_modules": True})
    needed = _reachable(tape, [v for _, v in outputs])
    args = ", ".join(arg for arg, _ in inputs)
    lines = [f"def {name}({args}):", f'    """{doc}"""']
    for arg, symbols in inputs:
        lines.append(f"    {arg} = numpy.asarray({arg}, dtype=float)")
        for i, s in enumerate(symbols):
            if s in needed:
                lines.append(f"    {s} = {arg}[..., {i}]")
    for symbol, expr in tape.entries:
        if symbol in needed:
            lines.append(f"    {symbol} = {printer.doprint(expr)}")
    lead = ", ".join(f"{arg}.shape[:-1]" for arg, _ in inputs)
    lines.append(f"    out = numpy.zeros(numpy.broadcast_shapes({lead}) + {tuple(shape)!r})")
    for index, value in outputs:
        if value != 0:
            target = ", ".join(str(i) for i in index)
            lines.append(f"    out[..., {target}] = {printer.doprint(value)}")
    lines.append("    return out")
    return "\n".join(lines) + "\n"

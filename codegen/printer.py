"""Print SymPy expression groups as batch-vectorised NumPy functions.

Every printed function takes one array ``y`` whose last axis is the stacked argument vector
(for a mode: x, u, p, t, and the contact forces λ where the mode has them) and any number of
leading batch axes, and returns ``(..., n_out)``, ``(..., n_out, n_y)`` or
``(..., n_out, n_y, n_y)``.  Common subexpressions are eliminated per function.  The output is
deterministic: the same expressions always print to the same text.
"""

from __future__ import annotations

import keyword

import sympy as sp
from sympy.printing.numpy import NumPyPrinter

_RESERVED = {"y", "out", "numpy", "shape"}


class _Printer(NumPyPrinter):
    def _print_Float(self, expr):  # full precision, stable text
        return repr(float(expr))


def local_names(symbols) -> list[str]:
    """Readable, collision-free Python names for the argument symbols."""
    names, seen = [], set()
    for i, s in enumerate(symbols):
        name = str(s)
        if (not name.isidentifier() or keyword.iskeyword(name) or name in _RESERVED
                or name.startswith("_") or name in seen):
            name = f"y{i}"
        seen.add(name)
        names.append(name)
    return names


def derivative_tensors(exprs: sp.Matrix, args: list) -> tuple[list, list, list]:
    """Flat lists of (index, expr) for value, Jacobian and Hessian of a column of expressions."""
    value = [((i,), e) for i, e in enumerate(exprs)]
    jac, hess = [], []
    for i, e in enumerate(exprs):
        grads = [sp.diff(e, a) for a in args]
        for j, dj in enumerate(grads):
            if dj != 0:
                jac.append(((i, j), dj))
                for k in range(j, len(args)):
                    dk = sp.diff(dj, args[k])
                    if dk != 0:
                        hess.append(((i, j, k), dk))
    return value, jac, hess


def _body(args: list, entries: list, index_prefix: str) -> tuple[list, list]:
    """Argument unpacking + CSE temporaries, and the printed entry expressions."""
    printer = _Printer({"fully_qualified_modules": True})
    names = local_names(args)
    mapping = {a: sp.Symbol(n) for a, n in zip(args, names)}
    exprs = [sp.sympify(e).xreplace(mapping) for _, e in entries]
    used = set().union(*(e.free_symbols for e in exprs)) if exprs else set()
    temps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_c"), order="canonical")
    lines = []
    for i, n in enumerate(names):
        if sp.Symbol(n) in used or any(sp.Symbol(n) in t.free_symbols for _, t in temps):
            lines.append(f"    {n} = y[{index_prefix}{i}]")
    for sym, val in temps:
        lines.append(f"    {sym} = {printer.doprint(val)}")
    return lines, [printer.doprint(expr) for expr in reduced]


def print_function(name: str, doc: str, args: list, entries: list, shape: tuple) -> str:
    """One NumPy function computing ``entries`` (index → expr) into an array of ``shape``.

    For rank-3 entries (Hessians) only j ≤ k is given; the symmetric entry is filled too.
    """
    lines = [f"def {name}(y):", f'    """{doc}"""', "    y = numpy.asarray(y, dtype=float)"]
    body, texts = _body(args, entries, "..., ")
    lines += body
    lines.append(f"    out = numpy.zeros(y.shape[:-1] + {tuple(shape)!r})")
    for (index, _), text in zip(entries, texts):
        if text == "0":             # out starts as zeros
            continue
        target = f"out[..., {', '.join(str(i) for i in index)}]"
        if len(index) == 3 and index[1] != index[2]:
            mirror = f"out[..., {index[0]}, {index[2]}, {index[1]}]"
            lines.append(f"    {target} = {mirror} = {text}")
        else:
            lines.append(f"    {target} = {text}")
    lines.append("    return out")
    return "\n".join(lines) + "\n"


def print_point_function(name: str, doc: str, args: list, entries: list) -> str:
    """The value of a group at one point, written into ``out`` (scalar code, no allocation).

    Plain Python on 1-d arrays (``numpy`` functions of scalars), so that a JIT compiler
    (numba, :mod:`sqp_robust.kernels`) compiles it as it stands; same expressions and CSE as
    the batched function.
    """
    lines = [f"def {name}(y, out):", f'    """{doc}"""']
    body, texts = _body(args, entries, "")
    lines += body
    for (index, _), text in zip(entries, texts):
        lines.append(f"    out[{index[0]}] = {text}")
    if not entries:
        lines.append("    pass")
    return "\n".join(lines) + "\n"


def structural_pairs(hess: list, m: int) -> list[int]:
    """The flattened argument pairs a·m + b (both orders, ascending) in which some second
    derivative of the group is not identically zero."""
    return sorted({j * m + k for _, j, k in (e[0] for e in hess)}
                  | {k * m + j for _, j, k in (e[0] for e in hess)})


def print_compact_hessian(name: str, doc: str, args: list, hess: list, n: int) -> str:
    """The second derivatives on the structural pairs only (:func:`structural_pairs`):
    ``(..., n, len(pairs))``, column c the pair ``pairs[c]`` — the same expressions and CSE
    as the dense ``_hess`` function, without its (..., n, m, m) zeros."""
    m = len(args)
    pairs = structural_pairs(hess, m)
    column = {pair: c for c, pair in enumerate(pairs)}
    lines = [f"def {name}(y):", f'    """{doc}"""', "    y = numpy.asarray(y, dtype=float)"]
    body, texts = _body(args, hess, "..., ")
    lines += body
    lines.append(f"    out = numpy.zeros(y.shape[:-1] + {(n, len(pairs))!r})")
    for ((i, j, k), _), text in zip(hess, texts):
        if text == "0":
            continue
        target = f"out[..., {i}, {column[j * m + k]}]"
        if j != k:
            target += f" = out[..., {i}, {column[k * m + j]}]"
        lines.append(f"    {target} = {text}")
    lines.append("    return out")
    return "\n".join(lines) + "\n"


def print_group(group: str, exprs: sp.Matrix, args: list, what: str) -> str:
    """Value, Jacobian and Hessian functions ``group``, ``group_jac``, ``group_hess``,
    ``group_point`` (the value at one point, for the compiled kernels), and the structure of
    the derivatives: ``group_jac_directions`` (the arguments a with ∂/∂a not identically
    zero), ``group_hess_pairs`` (:func:`structural_pairs`) with ``group_hess_compact`` (the
    second derivatives on those pairs alone, :func:`print_compact_hessian`)."""
    exprs = sp.Matrix(exprs)
    n, m = exprs.shape[0], len(args)
    value, jac, hess = derivative_tensors(exprs, args)
    directions = tuple(sorted({j for (_, j), _ in jac}))
    pairs = tuple(structural_pairs(hess, m))
    return "\n\n".join([
        print_function(group, f"{what}: shape (..., {n}).", args, value, (n,)),
        print_function(f"{group}_jac", f"Jacobian of {what} in the arguments: (..., {n}, {m}).",
                       args, jac, (n, m)),
        print_function(f"{group}_hess", f"Second derivatives of {what}: (..., {n}, {m}, {m}).",
                       args, hess, (n, m, m)),
        print_point_function(f"{group}_point", f"{what} at one point y, into out ({n},).",
                             args, value),
        f"{group}_jac_directions = {directions!r}\n{group}_hess_pairs = {pairs!r}\n",
        print_compact_hessian(f"{group}_hess_compact",
                              f"Second derivatives of {what} on {group}_hess_pairs: "
                              f"(..., {n}, {len(pairs)}).", args, hess, n),
    ])

"""The model at one point, compiled (numba; importing this module needs numba).

The generated point functions ``<group>_point(y, out)`` compiled as C callables and called by
address (:func:`point`, :func:`call_point`, :func:`call_point_at`); the contact KKT system's
pivoted solve (:func:`kkt_work`, ``_pivoted_kkt``, :func:`call_pivoted`); :func:`rates`, the
field (explicit, or from the contact KKT system), and :func:`contact_forces`, which every loop
of :mod:`sqp_robust.kernels._solver` and of :mod:`sqp_robust.kernels._replay`
evaluates; the ``fns`` tuple types of the two mode kinds; :func:`borrowed`, arrays without
their reference count for those loops.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils, errors, ir_utils
from numba.extending import intrinsic, overload

# a generated point function compiled as a C callable, void f(const double *y, double *out)
POINT_SIGNATURE = types.void(types.CPointer(types.float64), types.CPointer(types.float64))


def point(fn):
    """Compile a generated ``<group>_point(y, out)`` function as a C callable (cached next to
    its module; NumPy floating-point semantics: x/0 is inf, as in the reference).  The kernels
    take its ``address`` (an int64) and call it with :func:`call_point`: a first-class numba
    function value would cost ≈ 30 ns more per call once passed on to a helper."""
    return numba.cfunc(POINT_SIGNATURE, cache=True, error_model="numpy")(fn)


def _require_contiguous(name, *arrays):
    for arr in arrays:
        if not (isinstance(arr, types.Array) and arr.dtype == types.float64
                and arr.layout == "C"):
            raise errors.TypingError(f"{name} needs contiguous float64 arrays, got {arr}")


def _call_by_address(context, builder, signature, args, arrays, fn_args):
    """Call the C function at address args[0] with the data pointers of the array arguments
    at positions ``arrays`` (each shifted by the int64 argument after it, or not) followed by
    the int64 arguments at positions ``fn_args``."""
    double_ptr = ir.DoubleType().as_pointer()
    pointers = []
    for position, offset in arrays:
        data = context.make_array(signature.args[position])(context, builder,
                                                            args[position]).data
        pointers.append(data if offset is None else builder.gep(data, [args[offset]]))
    fn_type = ir.FunctionType(ir.VoidType(), [double_ptr] * len(pointers)
                              + [ir.IntType(64)] * len(fn_args))
    fn = builder.inttoptr(args[0], fn_type.as_pointer())
    builder.call(fn, pointers + [args[i] for i in fn_args])
    return context.get_dummy_value()


@intrinsic
def call_point(typingctx, address, y, out, offset):
    """Call the point function at ``address`` (from :func:`point`) on contiguous y, writing
    from out[offset] on.  (An intrinsic, not a helper taking views: a jitted call with array
    arguments in a per-point loop costs reference counting at every pass even when not taken.)
    """
    _require_contiguous("call_point", y, out)

    def codegen(context, builder, signature, args):
        return _call_by_address(context, builder, signature, args, [(1, None), (2, 3)], [])

    return types.void(types.int64, y, out, types.int64), codegen


@intrinsic
def call_point_at(typingctx, address, y, y_offset, out, out_offset):
    """:func:`call_point` on y from y[y_offset] on: rows of a C-contiguous batch without taking
    a view of each (a view is reference counted)."""
    _require_contiguous("call_point_at", y, out)

    def codegen(context, builder, signature, args):
        return _call_by_address(context, builder, signature, args, [(1, 2), (3, 4)], [])

    return types.void(types.int64, y, types.int64, out, types.int64), codegen


def _without_reference_count(context, builder, typ, value):
    if not isinstance(typ, types.Array):
        return value
    array = context.make_array(typ)(context, builder, value=value)
    array.meminfo = cgutils.get_null_value(array.meminfo.type)
    array.parent = cgutils.get_null_value(array.parent.type)
    return array._getvalue()


@intrinsic
def borrowed(typingctx, pack):
    """``pack`` — an array, or a tuple (named or not) of arrays and scalars — with every
    array's reference count left out: the same data, shape and strides, no meminfo.  numba
    reference counts an array wherever a variable binds it (two atomic operations per array at
    every call of an inlined helper, where its pruning cannot remove them); a borrowed array's
    are on a null pointer and compile to nothing.  Only for arrays that outlive every use of
    the borrowed ones: a kernel's arguments, or buffers its caller holds."""
    if isinstance(pack, types.BaseTuple):
        members = list(pack)
    elif isinstance(pack, types.Array):
        members = []
    else:
        raise errors.TypingError(f"borrowed takes an array or a tuple of arrays, got {pack}")

    def codegen(context, builder, signature, args):
        if not members:
            return _without_reference_count(context, builder, pack, args[0])
        out = args[0]
        for i, typ in enumerate(members):
            item = _without_reference_count(context, builder, typ,
                                            builder.extract_value(out, i))
            out = builder.insert_value(out, item, i)
        return out

    return pack(pack), codegen


def _borrowed_aliases_its_argument(lhs, args, alias_map, arg_aliases):
    """numba's alias analysis: ``lhs = borrowed(x)`` aliases x, so that its dead-code
    elimination (run after inlining) keeps the writes into a borrowed array."""
    rhs = args[0].name
    if rhs in arg_aliases:
        arg_aliases.add(lhs)
    else:
        alias_map.setdefault(rhs, set()).add(lhs)
        alias_map.setdefault(lhs, set()).add(rhs)


ir_utils.alias_func_extensions[("borrowed", __name__)] = _borrowed_aliases_its_argument


# the pivoted KKT solve as a C callable: void f(const double *y, double *work, int64 size of
# y, int64 n_q, int64 n_λ, int64 M, int64 Q, int64 J, int64 J̇q̇) — see :func:`rates`
PIVOTED_SIGNATURE = types.void(types.CPointer(types.float64), types.CPointer(types.float64),
                               *([types.int64] * 7))


@intrinsic
def call_pivoted(typingctx, address, y, work, n_y, n_q, n_l, m_fn, q_fn, j_fn, b_fn):
    """Call the pivoted KKT solve at ``address`` (:data:`PIVOTED_SIGNATURE`) on contiguous y
    and work, like :func:`call_point`: no reference counting of the arrays."""
    _require_contiguous("call_pivoted", y, work)

    def codegen(context, builder, signature, args):
        return _call_by_address(context, builder, signature, args, [(1, None), (2, None)],
                                list(range(3, 10)))

    return types.void(types.int64, y, work, *([types.int64] * 7)), codegen


@numba.njit(cache=True, error_model="numpy")
def _solve_in_place(work, k0, n):
    """work[0:n] ← K⁻¹ work[0:n], K the n × n matrix stored row-major from work[k0] (and
    overwritten: its diagonal holds the pivots' reciprocals), by Gaussian elimination with
    partial pivoting.  Unlike numba's ``np.linalg.solve`` it does not raise on a non-finite
    K: NaN and inf propagate, as in NumPy's batched solve, and the replay classifies the
    sample as ``numerical``."""
    for k in range(n):
        pivot_row, best = k, abs(work[k0 + k * n + k])
        for i in range(k + 1, n):
            if abs(work[k0 + i * n + k]) > best:
                pivot_row, best = i, abs(work[k0 + i * n + k])
        if pivot_row != k:         # columns < k are eliminated and never read again
            for j in range(k, n):
                a, b = k0 + k * n + j, k0 + pivot_row * n + j
                work[a], work[b] = work[b], work[a]
            work[k], work[pivot_row] = work[pivot_row], work[k]
        # one division per pivot (a division costs ~10 multiplications; 0 → inf, NaN as before)
        inverse = 1.0 / work[k0 + k * n + k]
        work[k0 + k * n + k] = inverse
        for i in range(k + 1, n):
            factor = work[k0 + i * n + k] * inverse
            if factor != 0.0:
                for j in range(k + 1, n):
                    work[k0 + i * n + j] -= factor * work[k0 + k * n + j]
                work[i] -= factor * work[k]
    for k in range(n - 1, -1, -1):
        acc = work[k]
        for j in range(k + 1, n):
            acc -= work[k0 + k * n + j] * work[j]
        work[k] = acc * work[k0 + k * n + k]


@numba.njit(cache=True, error_model="numpy")
def kkt_work(n_q, n_l):
    """The flat work array of :func:`rates`: w = (q̈, λ) (n), then the KKT matrix (n²), M
    (n_q²) and J (n_λ n_q), n = n_q + n_λ."""
    n = n_q + n_l
    return np.empty(n + n * n + n_q * n_q + n_l * n_q)


@numba.cfunc(PIVOTED_SIGNATURE, cache=True, error_model="numpy")
def _pivoted_kkt(y_ptr, work_ptr, y_size, n_q, n_l, m_fn, q_fn, j_fn, b_fn):
    """work[:n_q + n_λ] ← (q̈, λ) of [[M, −Jᵀ], [J, 0]] (q̈, λ) = (Q, −J̇q̇) at y, assembled
    from the point functions and solved with partial pivoting (the work layout of
    :func:`kkt_work`)."""
    n = n_q + n_l
    y = numba.carray(y_ptr, y_size)
    work = numba.carray(work_ptr, n + n * n + n_q * n_q + n_l * n_q)
    k0 = n
    m0 = k0 + n * n
    j0 = m0 + n_q * n_q
    call_point(m_fn, y, work, m0)
    call_point(q_fn, y, work, 0)
    for i in range(n_q):
        for j in range(n_q):
            work[k0 + i * n + j] = work[m0 + i * n_q + j]
    if n_l > 0:
        call_point(j_fn, y, work, j0)
        call_point(b_fn, y, work, n_q)
        for i in range(n_l):
            work[n_q + i] = -work[n_q + i]
            for j in range(n_q):
                work[k0 + (n_q + i) * n + j] = work[j0 + i * n_q + j]
                work[k0 + j * n + n_q + i] = -work[j0 + i * n_q + j]
            for j in range(n_l):
                work[k0 + (n_q + i) * n + n_q + j] = 0.0
    _solve_in_place(work, k0, n)


def pivoted_kkt_address() -> int:
    """The address of the pivoted KKT solve, entry 5 of a Lagrangian ``fns``."""
    return int(_pivoted_kkt.address)


def rates(fns, n_q, n_l, y, out, work):
    """ẋ at one point y into out: the explicit field (``fns`` = (f,)) or, for a Lagrangian mode
    (``fns`` = (M, Q, J, J̇q̇, D, pivoted, F)), (q̇, q̈) from the contact KKT system
    [[M, −Jᵀ], [J, 0]] (q̈, λ) = (Q, −J̇q̇) (compiled.py), λ left in work[n_q:n_q + n_λ].
    D, where its address is not 0, is the generated ``<mode>_dynamics_point``
    (codegen/kkt.py): the solve in straight-line code without pivoting, which says whether its
    pivots passed their checks; where they did not (or without D) :func:`_pivoted_kkt` assembles
    the system and solves it with partial pivoting.  Both are called by address: a jitted call
    taking arrays here would cost their reference counting at every point.  The mode kind is
    the length of the ``fns`` tuple, so each kind compiles to its own straight-line code."""


@overload(rates, inline="always")
def _rates_overload(fns, n_q, n_l, y, out, work):
    if isinstance(fns, types.UniTuple) and fns.count == 1:
        def explicit(fns, n_q, n_l, y, out, work):
            call_point(fns[0], y, out, 0)
        return explicit

    def lagrangian(fns, n_q, n_l, y, out, work):
        n = n_q + n_l
        if fns[4] != 0:
            call_point(fns[4], y, work, 0)
        if fns[4] == 0 or work[n] != 1.0:
            call_pivoted(fns[5], y, work, y.size, n_q, n_l, fns[0], fns[1], fns[2],
                         fns[3])
        for i in range(n_q):
            out[i] = y[n_q + i]
            out[n_q + i] = work[i]
    return lagrangian


def contact_forces(fns, n_q, n_l, y, work):
    """The contact forces λ of a Lagrangian mode with contacts at y into
    work[n_q:n_q + n_λ] (what the constraints need): the generated ``<mode>_forces_point`` F,
    the last entry of ``fns``, where its address is not 0 and its pivots passed, else
    the pivoted solve, as in :func:`rates`.  Does nothing for an explicit mode."""


@overload(contact_forces, inline="always")
def _contact_forces_overload(fns, n_q, n_l, y, work):
    if isinstance(fns, types.UniTuple) and fns.count == 1:
        def explicit(fns, n_q, n_l, y, work):
            pass
        return explicit

    def lagrangian(fns, n_q, n_l, y, work):
        if fns[6] != 0:
            call_point(fns[6], y, work, 0)
        if fns[6] == 0 or work[n_q + n_l] != 1.0:
            call_pivoted(fns[5], y, work, y.size, n_q, n_l, fns[0], fns[1], fns[2],
                         fns[3])
    return lagrangian


EXPLICIT_FNS = types.UniTuple(types.int64, 1)      # (f,)
LAGRANGIAN_FNS = types.UniTuple(types.int64, 7)    # (M, Q, J, J̇q̇, D or 0, pivoted, F or 0)

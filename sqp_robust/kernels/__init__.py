"""The numba backend, one package and this one entry point: compiled kernels of the planned
simulation's RK4 loops (:mod:`sqp_robust.simulation.planned`) and of the replay.

Only this module is imported from outside the package; its private modules are the jitted
code: ``_point`` (the model at one point, called by address), ``_solver`` (the planned
simulation's loops and the replay's batched steps), ``_events`` and ``_replay`` (the
accurate replay's per-sample event loop), ``_kkt`` (the contact KKT system's implicit
derivatives).  What the rest of the package calls:
:func:`mode_kernels` and :func:`guard_point` (a model's jitted functions, memoised),
:func:`solver_loops` (the planned simulation's loops), :func:`replay_loop` (the accurate
replay's loop), :func:`kkt_solver` (the ``kkt`` of a Lagrangian mode's ``dynamics``),
:func:`available` and :func:`is_usable` (the selection below).

The planned simulation spends its time in per-sub-step Python overhead (the SLIP) or in many
small array operations (the quadruped).  Here the two loops of one mode run compiled:

* :func:`stage_points` — the state-only RK4 pass that finds every stage point
  y = (X, u, p, t) of the mode, calling the generated per-point value functions
  (``<group>_point``, printed by :mod:`sqp_robust.codegen` from the same SymPy expressions and
  CSE as the NumPy functions, compiled as C callables) by their addresses;
* :func:`propagate` — the RK4 recursion of x, Θ (eq. 4), ∂x/∂z and ∂Θ/∂z (second-order
  sensitivities) from the stage Jacobians and Hessians, which the generated NumPy code
  evaluates at all stage points of the mode in one batched call;
* :func:`kkt_solver` — w = (q̈, λ) of the contact KKT system with its first and second
  derivatives (:meth:`~sqp_robust.compiled.kinds.lagrangian.LagrangianField.accelerations`
  at order 2 — the robust formulation's linearisation: a loop over the points, one LU per
  point, instead of NumPy's batched inverse and the block-wise products of ∂M and ∂J; the
  generated NumPy code still evaluates M, J, Q, J̇q̇ and their derivatives);
* for the Monte Carlo replay (:mod:`sqp_robust.replays.engine`), :meth:`ModeKernels.rk_step`
  (one explicit Runge–Kutta step per sample — DOPRI5, RK4 — stages fused with the field),
  :meth:`ModeKernels.field` and :meth:`ModeKernels.constraints` (order 0, batched), and
  the accurate replay's whole per-sample event loop (:func:`replay_loop`, ``_replay``);
* :func:`branch_loop` — the extended branches' M-step RK4 recursion of x, Θ and their
  z-tangents (``_branch``; the guard-crossing rows and the event windows,
  :mod:`sqp_robust.tubes.compiled_branch`).

The arithmetic is that of the NumPy reference (:func:`sqp_robust.simulation.planned.rk4_step`), in
another order; ``tests/model/test_kernels.py`` checks both agree to 1e-12.  Why numba: see
``docs/performance.md``.  Every kernel has ``cache=True`` (compiled once per machine, loaded
from ``__pycache__`` afterwards); the model's functions are passed as a tuple of addresses
(its length is the mode kind), so the cache does not depend on which model is run.

Selection: ``SQP_ROBUST_KERNELS=numpy`` forces the NumPy reference; the default ``auto`` uses
the compiled kernels when numba imports and the model's generated module has the point
functions (modules generated before they existed run on the reference, and so do modules
built in memory: numba cannot cache what has no source file.  A ``--model-file`` model's
module is executed from its file in the code cache, :mod:`sqp_robust.compiled.modulefile`,
and runs compiled; built in memory only where that cache is off or cannot be used).
"""

from __future__ import annotations

import functools
import importlib
import os
import warnings
from pathlib import Path
from typing import Optional

import numpy as np

ENV_VAR = "SQP_ROBUST_KERNELS"
EXPLICIT, LAGRANGIAN = 0, 1
# the compiled point functions of each dynamics kind (sqp_robust.compiled.kinds): the kernels'
# code for the kind, and the generated point function that marks a module as having them
KERNEL_KINDS = {"explicit": (EXPLICIT, "f"), "lagrangian": (LAGRANGIAN, "M")}


def requested() -> str:
    """``numpy`` or ``auto`` (the environment variable, validated)."""
    value = os.environ.get(ENV_VAR, "auto").strip().lower()
    return value if value in ("numpy", "auto", "numba") else "auto"


@functools.lru_cache(maxsize=1)
def _compiled():
    """The numba kernels (compiled or loaded from the cache on first use), or None."""
    try:
        import numba  # noqa: F401 - without numba nothing compiles, and nothing is announced
    except ImportError:
        return None
    notice_if_cold(Path(__file__).with_name("_solver.py"), "the solver's kernels")
    try:
        from sqp_robust.kernels import _solver
    except ImportError:
        return None
    return _solver


def solver_loops():
    """The jitted loops of the planned simulation (``_solver``: ``propagate``, ``stage_points``,
    …), or None (numba missing, or ``SQP_ROBUST_KERNELS=numpy`` now)."""
    return _compiled() if available() else None


def kkt_solver():
    """The compiled implicit derivatives of the contact KKT system, as the ``kkt`` argument of
    :meth:`sqp_robust.compiled.model.CompiledMode.dynamics` (a callable (M, J, r, order) →
    :class:`~sqp_robust.compiled.evaluation.Evaluation` of w = (q̈, λ)), or None (numba
    missing, or ``SQP_ROBUST_KERNELS=numpy`` now: the NumPy reference)."""
    return _kkt_call if available() and _kkt_module() is not None else None


@functools.lru_cache(maxsize=1)
def _kkt_module():
    try:
        from sqp_robust.kernels import _kkt
    except ImportError:
        return None
    return _kkt


def _kkt_call(M, J, r, order: int, structure=None):
    """:func:`kkt_solver`'s callable: the Evaluations M (…, n_q, n_q[, …]), J (…, n_λ, n_q[, …])
    or None, r (…, n[, …]) flattened to points and passed to ``_kkt.kkt_derivatives``.  With
    ``structure`` (a :class:`~sqp_robust.compiled.evaluation.SecondOrderStructure`, the
    generated modules' structural non-zeros) M, J, r come at order 1 and their second
    derivatives on their structural pairs; without, the directions are found in the dense
    arrays (:func:`_nonzero_directions`) — the same arithmetic either way."""
    from sqp_robust.compiled.evaluation import Evaluation

    n_q, lead = M.value.shape[-1], M.value.shape[:-2]
    n_y = r.jac.shape[-1]
    n = r.value.shape[-1]
    P = int(np.prod(lead, dtype=int))

    def flat(a, tail):
        return np.ascontiguousarray(a, dtype=float).reshape((P,) + tail)

    n_l = n - n_q
    empty = np.empty((P, 0, n_q))
    Jv = empty if J is None else flat(J.value, (n_l, n_q))
    Jj = empty[..., None] if J is None else flat(J.jac, (n_l, n_q, n_y))
    Mj = flat(M.jac, (n_q, n_q, n_y))
    second = order >= 2
    if not second:
        pairs = r_pairs = np.empty(0, dtype=np.int64)
        Mc, Jc, rc = np.empty((P, 0, 0, 0)), np.empty((P, 0, 0, 0)), np.empty((P, 0, 0))
        first = _nonzero_directions(Mj, Jj, n_y)
    elif structure is not None:
        pairs, r_pairs, first = structure.pairs, structure.r_pairs, structure.first
        k = pairs.size
        Mc = flat(structure.M_second, (n_q, n_q, k))
        Jc = empty[..., None] if J is None else flat(structure.J_second, (n_l, n_q, k))
        rc = flat(structure.r_second, (n, r_pairs.size))
    else:
        Mh = flat(M.hess, (n_q, n_q, n_y * n_y))
        Jh = empty[..., None] if J is None else flat(J.hess, (n_l, n_q, n_y * n_y))
        pairs, first = _nonzero_directions(Mh, Jh, n_y * n_y), _nonzero_directions(Mj, Jj, n_y)
        Mc, Jc = np.ascontiguousarray(Mh[..., pairs]), np.ascontiguousarray(Jh[..., pairs])
        rc, r_pairs = flat(r.hess, (n, n_y * n_y)), np.arange(n_y * n_y, dtype=np.int64)
    w, wy = np.empty((P, n)), np.empty((P, n, n_y))
    wyy = np.empty((P, n, n_y, n_y) if second else (P, 0, 0, 0))
    _kkt_module().kkt_derivatives(flat(M.value, (n_q, n_q)), Mj, Mc, Jv, Jj, Jc,
                                  flat(r.value, (n,)), flat(r.jac, (n, n_y)), rc, r_pairs,
                                  int(order), first, pairs, w, wy, wyy)
    return Evaluation(w.reshape(lead + (n,)), wy.reshape(lead + (n, n_y)),
                      wyy.reshape(lead + (n, n_y, n_y)) if second else None)


def _nonzero_directions(Md, Jd, size: int) -> np.ndarray:
    """The derivative directions (the flattened last axes) in which M's or J's derivative is
    non-zero at some point: the only ones the KKT derivatives need to apply."""
    mask = np.zeros(size, dtype=bool)
    for D in (Md, Jd):
        if D.size:
            mask |= np.any(D.reshape(-1, size) != 0, axis=0)
    return np.nonzero(mask)[0].astype(np.int64)


def branch_loop():
    """The compiled M-step RK4 recursion of the extended branches (``_branch``:
    ``branch_propagate``; :mod:`sqp_robust.tubes.compiled_branch`), or None (numba missing,
    or ``SQP_ROBUST_KERNELS=numpy`` now)."""
    return _kernel_module("_branch", "the event branches' kernel") if available() else None


def ball_kernel():
    """The compiled bisection of the back-off's trust-region subproblem (``_ball``:
    ``ball_bisection``; :func:`sqp_robust.solver.backoff.ball_minimum`), or None (numba
    missing, or ``SQP_ROBUST_KERNELS=numpy`` now)."""
    return (_kernel_module("_ball", "the back-off's subproblem kernel") if available()
            else None)


@functools.lru_cache(maxsize=None)
def _kernel_module(name: str, what: str):
    """The kernel module ``sqp_robust.kernels.<name>`` (its first compile on this machine
    announced as ``what``: :func:`notice_if_cold`), or None where it does not import."""
    try:
        module = importlib.import_module(f"sqp_robust.kernels.{name}")
    except ImportError:
        return None
    notice_if_cold(Path(__file__).with_name(f"{name}.py"), what)
    return module


def replay_loop():
    """The compiled accurate replay (``_replay``: ``replay_mode`` and its status codes), or
    None (numba missing, or ``SQP_ROBUST_KERNELS=numpy`` now)."""
    return _replay_module() if available() else None


@functools.lru_cache(maxsize=1)
def _replay_module():
    try:
        from sqp_robust.kernels import _replay
    except ImportError:
        return None
    # compiled on its first call (no explicit signatures): say so now if that will take long
    replay_cache_was_cold()
    return _replay


@functools.lru_cache(maxsize=1)
def replay_cache_was_cold() -> bool:
    """Whether numba's cache held no compiled replay loop when this process first needed it
    (said on stderr then: :func:`notice_if_cold`)."""
    return notice_if_cold(Path(__file__).with_name("_replay.py"), "the Monte Carlo replay loop")


COLD_NOTICE = ("numba: compiling {what} — the first run on this machine or "
               "after an update, up to a minute, once (cached in {where})")


def numba_cache_dirs(source: Path) -> list[Path]:
    """Where numba may keep the cache of the functions of ``source`` (numba's own locators, in
    its order): ``$NUMBA_CACHE_DIR/<dir>_<sha1 of dir>`` if set, else ``__pycache__`` beside
    the file, else the user-wide numba cache directory."""
    import hashlib

    from numba.core import config

    folder = source.resolve().parent
    subpath = f"{folder.name}_{hashlib.sha1(str(folder).encode()).hexdigest()}"
    if config.CACHE_DIR:
        return [Path(config.CACHE_DIR) / subpath]
    dirs = [folder / "__pycache__"]
    try:
        from numba.misc.appdirs import AppDirs

        dirs.append(Path(AppDirs(appname="numba", appauthor=False).user_cache_dir) / subpath)
    except Exception:  # noqa: BLE001 - an old numba without it: the in-tree cache only
        pass
    return dirs


def cache_is_cold(source: Path) -> bool:
    """No usable numba cache index of ``source``'s functions: its kernels will be compiled.

    An index is usable when it carries the source stamp numba would compute for the file now
    (numba's own locator: a hash of the content in numba ≥ 0.60, else mtime and size), the
    test numba makes before it loads a cached function; a few small reads, nothing compiled.
    """
    import pickle

    stamp = _source_stamp(source)
    for folder in numba_cache_dirs(source):
        try:
            indexes = list(folder.glob(f"{source.stem}.*.nbi"))
        except OSError:
            continue
        for index in indexes:
            try:
                with open(index, "rb") as f:
                    pickle.load(f)                       # numba's version
                    saved, overloads = pickle.loads(f.read())
            except Exception:  # noqa: BLE001 - unreadable or foreign: not a usable index
                continue
            if overloads and (saved == stamp if stamp is not None else
                              index.stat().st_mtime >= source.stat().st_mtime):
                return False
    return True


def _source_stamp(source: Path):
    """The stamp numba's in-tree locator gives ``source`` (None if numba has no such API)."""
    from numba.core import caching

    locator = getattr(caching, "InTreeCacheLocator", None) or \
        getattr(caching, "_InTreeCacheLocator", None)

    def probe():
        pass

    try:
        return locator(probe, str(source)).get_source_stamp()
    except Exception:  # noqa: BLE001 - another numba: fall back to the index's mtime
        return None


def notice_if_cold(source: Path, what: str, stream=None) -> bool:
    """One stderr line, once per process and ``what``, when ``source``'s kernels are about to
    be compiled (:func:`cache_is_cold`); returns whether it was shown."""
    try:
        cold = cache_is_cold(source)
    except Exception:  # noqa: BLE001 - the notice is a courtesy; never fail a run over it
        return False
    if cold:
        _announce(what, str(numba_cache_dirs(source)[0]), stream)
    return cold


@functools.lru_cache(maxsize=None)
def _announce(what: str, where: str, stream) -> None:
    import sys

    out = sys.stderr if stream is None else stream
    try:
        out.write(COLD_NOTICE.format(what=what, where=where) + "\n")
        out.flush()
    except (OSError, ValueError, AttributeError):
        pass


def available() -> bool:
    return requested() != "numpy" and _compiled() is not None


class ModeKernels:
    """The jitted point functions of one mode and the kernels that call them."""

    def __init__(self, mode, module):
        nk = _compiled()
        self.nk = nk
        name = mode.name
        self.kind = KERNEL_KINDS[mode.kind][0]
        if self.kind == EXPLICIT:
            f = nk.point(getattr(module, f"{name}_f_point"))
            points = (f,)
        else:
            M = nk.point(getattr(module, f"{name}_M_point"))
            Q = nk.point(getattr(module, f"{name}_Q_point"))
            if mode.contacts:
                J = nk.point(getattr(module, f"{name}_J_point"))
                b = nk.point(getattr(module, f"{name}_Jdqd_point"))
            else:
                J = b = M
            # the generated straight-line solves D, F (codegen/kkt.py); a module generated
            # before them has neither (address 0), and the pivoted solve runs instead
            solves = [getattr(module, f"{name}_{what}_point", None)
                      for what in ("dynamics", "forces")]
            solves = [None if fn is None else nk.point(fn) for fn in solves]
            points = (M, Q, J, b) + tuple(fn for fn in solves if fn is not None)
        self._points = points       # the compiled callables stay alive with their addresses
        self.fns = tuple(int(fn.address) for fn in points)
        if self.kind == LAGRANGIAN:
            D, F = (0 if fn is None else int(fn.address) for fn in solves)
            self.fns = self.fns[:4] + (D, nk.pivoted_kkt_address(), F)
        self.n_q = mode.model.n_q
        self.n_l = mode.n_lambda
        # the kernels have one explicit signature per mode kind: call this kind's compiled
        # entry point directly (numba's dispatcher would type the arguments at every call)
        fns_type = nk.EXPLICIT_FNS if self.kind == EXPLICIT else nk.LAGRANGIAN_FNS
        self._stage_points = _entry_point(nk.stage_points, fns_type)
        self._field_batch = _entry_point(nk.field_batch, fns_type)
        self._constraints_batch = _entry_point(nk.constraints_batch, fns_type)
        self._explicit_rk = _entry_point(nk.explicit_rk_batch, fns_type)
        self.n_x, self.n_y = mode.model.n_x, mode.model.n_y
        self.n_c = len(mode.constraint_names)
        c_point = getattr(module, f"{name}_c_point", None)
        self._constraints = None if c_point is None else nk.point(c_point)
        self.constraints_point = None if c_point is None else int(self._constraints.address)

    def field(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(ẋ (…, n_x), contact forces λ (…, n_λ)) at the points y (…, n_y), compiled:
        the replay's order-0 :meth:`sqp_robust.compiled.model.CompiledMode.dynamics`."""
        lead = y.shape[:-1]
        Y = np.ascontiguousarray(y, dtype=float).reshape(-1, self.n_y)
        xdot = np.empty((Y.shape[0], self.n_x))
        forces = np.empty((Y.shape[0], self.n_l))
        self._field_batch(self.fns, self.n_q, self.n_l, Y, xdot, forces)
        return xdot.reshape(lead + (self.n_x,)), forces.reshape(lead + (self.n_l,))

    def rk_step(self, tableau, x, u, p, t, h, k_first=None):
        """One explicit Runge–Kutta step of the batch for this mode's field at inputs u
        (n, n_u) and parameters p (n, n_p), compiled, stages fused with the field.

        ``tableau`` = (nodes, A, weights); ``k_first`` is stage 0 if known (FSAL).
        Returns (x_new, stages K (n, stages, n_x))."""
        nodes, A, weights = tableau
        n = x.shape[0]
        K = np.empty((n, nodes.size, self.n_x))
        if k_first is not None:
            K[:, 0] = k_first
        x_new = np.empty((n, self.n_x))
        c = np.ascontiguousarray
        self._explicit_rk(self.fns, self.n_q, self.n_l, c(x, dtype=float),
                          c(u, dtype=float), c(p, dtype=float), c(t, dtype=float),
                          c(h, dtype=float), nodes, A, weights, int(k_first is not None), K,
                          x_new)
        return x_new, K

    def constraints(self, y: np.ndarray) -> np.ndarray:
        """The mode's constraint values (…, n_c) at y (…, n_y), compiled (order 0 of
        :meth:`sqp_robust.compiled.model.CompiledMode.constraints`: with the contact forces)."""
        lead = y.shape[:-1]
        Y = np.ascontiguousarray(y, dtype=float).reshape(-1, y.shape[-1])
        out = np.empty((Y.shape[0], self.n_c))
        self._constraints_batch(self.fns, self.n_q, self.n_l, self.constraints_point, Y, out)
        return out.reshape(lead + (self.n_c,))

    def stage_points(self, x0, inputs, p, t0: float, h: float, substeps: int):
        """(Y (N, S, 4, n_y), index of the first interval ending non-finite or −1)."""
        N, n_y = inputs.shape[0], x0.size + inputs.shape[1] + p.size + 1
        Y = np.empty((N, substeps, 4, n_y))
        bad = self._stage_points(self.fns, self.n_q, self.n_l,
                                 np.ascontiguousarray(x0, dtype=float),
                                 np.ascontiguousarray(inputs, dtype=float),
                                 np.ascontiguousarray(p, dtype=float), float(t0), float(h),
                                 int(substeps), Y)
        return Y, int(bad)


def _entry_point(dispatcher, fns_type=None):
    """The compiled function of a kernel jitted with explicit signatures — the one whose first
    argument is ``fns_type`` (the mode kind), or its only one (arguments must then match it
    exactly: the callers pass contiguous float64 arrays and Python ints)."""
    signatures = [s for s in dispatcher.signatures if fns_type is None or s[0] == fns_type]
    (signature,) = signatures
    return dispatcher.overloads[signature].entry_point


def is_usable(model) -> bool:
    """Compiled kernels requested (now: the environment variable is read every call),
    importable, and the model has the point functions."""
    if not available():
        return False
    return _has_point_functions(model.module, tuple((m.name, m.kind) for m in model.modes))


@functools.lru_cache(maxsize=None)
def _has_point_functions(module, modes: tuple) -> bool:
    """Whether the generated ``module`` is a file with the point functions of every (name,
    kind) of ``modes`` (memoised per module: a property of the imported code, and the
    kernels' own check ran on every call of the solver's inner loops before)."""
    path = getattr(module, "__file__", None)
    if not (isinstance(path, str) and os.path.isfile(path)):
        return False          # built in memory (no code cache for it): numba cannot cache it
    return all(kind in KERNEL_KINDS and hasattr(module, f"{name}_{KERNEL_KINDS[kind][1]}_point")
               for name, kind in modes)


def mode_kernels(model, mode) -> Optional[ModeKernels]:
    """The compiled kernels of ``mode`` (one per generated module and mode, memoised: a
    problem's CompiledModel is rebuilt per solve, its jitted functions need not be), or
    None → the NumPy reference."""
    if not is_usable(model):
        return None
    return _mode_kernels(model.module, mode.index)


@functools.lru_cache(maxsize=None)
def _mode_kernels(module, index: int) -> Optional[ModeKernels]:
    from sqp_robust.compiled.model import CompiledModel

    model = CompiledModel(module)
    try:
        return ModeKernels(model.modes[index], module)
    except Exception as exc:        # numba could not compile or cache: the reference runs
        warnings.warn(f"compiled kernels unavailable for {model.name}: {exc}; using NumPy",
                      RuntimeWarning, stacklevel=3)
        return None


def guard_point(model, transition):
    """The jitted ``<source>_to_<target>_guard_point`` of a transition, or None (no compiled
    kernels for this model, or a module generated before the guards had point functions, or a
    guard on contact forces — g(y, λ): the replay's NumPy loop evaluates it, composed with the
    source mode's forces by ``CompiledTransition.guard``)."""
    if transition is None or not is_usable(model) or \
            getattr(transition, "guard_uses_forces", False):
        return None
    return _guard_point(model.module, f"{transition.source}_to_{transition.target}")


@functools.lru_cache(maxsize=None)
def _guard_point(module, stem: str):
    fn = getattr(module, f"{stem}_guard_point", None)
    if fn is None:
        return None
    try:
        return _compiled().point(fn)
    except Exception as exc:        # numba could not compile or cache: the NumPy loop runs
        warnings.warn(f"compiled guard {stem} unavailable: {exc}; the replay uses NumPy",
                      RuntimeWarning, stacklevel=3)
        return None

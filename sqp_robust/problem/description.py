"""The description of one robust planning problem: frozen dataclasses, and loading.

A :class:`Problem` says what is fixed — model, planned mode sequence, grid, x₀, uncertainty
set, cost, constraints, solver options.  Problem files are plain JSON; reading and validating
them is :mod:`sqp_robust.problem.schema` (every error names the field, nothing is executed).
Built-in problems are the JSON files of ``sqp_robust/problems/`` (``sqp-robust list``).

A problem normally names a built-in model.  A model of the user's own (a Python model file,
:func:`sqp_robust.compiled.usermodel.load_model_file`) is passed as ``model=`` to :func:`load_problem`
or :func:`problem_from_dict`; the Problem then carries it in ``model_override`` (not
serialised: ``to_json`` still writes only the model's name).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from sqp_robust.compiled.model import CompiledModel, load_model

TUBE_NORMS = ("ellipsoid", "box")
# the constructions of an event-timing window's early side (``tube.early_branch``)
EARLY_BRANCHES = ("post_backward", "reset_forward")
FORMULATIONS = ("nominal", "robust", "zero_order")
SOLVE_MODES = FORMULATIONS   # the 0.1 name (sqp_robust.problem.SOLVE_MODES warns; removed in 0.4)

# sanity limits (docs/hardening.md): far above any real problem, low enough that a typo
# (an extra digit) is an error rather than an hour of swapping
MAX_INTERVALS = 100_000
MAX_SUBSTEPS = 1_000
MAX_PLAN_BYTES = 2 * 2 ** 30      # estimated memory of the second-order sensitivities ∂Θ/∂z


class ProblemError(ValueError):
    """A problem file or argument is invalid; ``field`` names where."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field
        self.detail = message


HESSIANS = ("auto", "gauss_newton", "secant", "multi_secant")   # SolverOptions.hessian (solver/curvature.py)
# SolverOptions.globalisation (solver/filter.py, solver/trust_region.py)
GLOBALISATIONS = ("auto", "merit", "filter", "trust_region")
STOP_TESTS = ("step", "kkt")   # SolverOptions.stop (solver/termination.py kkt_converged)


@dataclass(frozen=True)
class SolverOptions:
    """Options of the SQP (:func:`sqp_robust.solver.api.solve`)."""

    max_iterations: int = 100
    tolerance: float = 1e-6            # on the max-norm of the scaled SQP step
    constraint_tolerance: float = 1e-6
    qp_solver: str = "auto"            # daqp (dense) / osqp (sparse), or a qpsolvers backend
    regularization: float = 1e-6       # added to the Gauss–Newton Hessian
    penalty: float = 100.0             # initial ℓ1 merit penalty (raised as needed)
    trust_region: float = 0.0          # > 0: box bound on the scaled step (0: none)
    line_search_steps: int = 20
    armijo: float = 1e-4
    osqp_eps: float = 1e-3            # ADMM tolerance before polishing (exact on success)
    osqp_eps_fallback: float = 1e-5   # ADMM tolerance when polishing fails
    osqp_max_iter: int = 4000
    verbose: bool = False
    # the QP's Hessian: Gauss–Newton (``gauss_newton``), or with the secant correction along
    # the last step (``secant``, sqp_robust.solver.curvature); ``auto``: secant in robust
    # solves with the contact-robust tube, Gauss–Newton otherwise
    hessian: str = "auto"
    # the step search: backtracking on the ℓ1 merit function (``merit``), the filter line
    # search with a second-order correction (``filter``, sqp_robust.solver.filter; Wächter &
    # Biegler 2006), or an ℓ∞ trust region on the QP step (``trust_region``, its radius
    # following the actual/predicted merit decrease; sqp_robust.solver.trust_region);
    # ``auto``: the merit search, switching to trust-region steps for the rest of the run
    # where its line search and recovery fail (instead of ending the run failed)
    globalisation: str = "auto"
    # a stationary window (solver/termination.py) of exact QP steps (DAQP) ends the run at
    # once instead of first tightening the QP tolerance, when the steps' linear contraction
    # leaves at most ``tolerance`` to go (termination.exact_stationary)
    exact_stationary: bool = False
    # the convergence test besides the violation: ``step`` (the scaled QP step below
    # ``tolerance``), or ``kkt``: that, or the QP's measure of the Lagrangian's stationarity
    # and complementarity below termination.KKT_TOLERANCE (termination.kkt_converged)
    stop: str = "step"


@dataclass(frozen=True)
class ModeSpec:
    name: str
    intervals: int
    dt_bounds: tuple[float, float]
    u_lower: np.ndarray
    u_upper: np.ndarray
    input_weights: np.ndarray
    guess_u: np.ndarray          # (N, n_u)
    guess_dt: float


@dataclass(frozen=True)
class ConstraintSpec:
    """A constraint of the plan: ``tightened`` — its rows are tightened (c − s·ρ − β ≥ 0) in
    a robust formulation (problem file and JSON key ``robust``; 0.2: ``ConstraintSpec.robust``,
    deprecated); ``failure``: the failure the Monte Carlo replay reports when it is violated."""

    mode: str
    name: str
    tightened: bool = True
    failure: Optional[str] = None   # failure mode reported by the Monte Carlo replay

    @property
    def robust(self) -> bool:
        """Deprecated name of :attr:`tightened` (*robust* is a formulation)."""
        warnings.warn("ConstraintSpec.robust is deprecated since sqp-robust 0.3; use "
                      "ConstraintSpec.tightened", DeprecationWarning, stacklevel=2)
        return self.tightened


class _FirstOrder:
    """``TubeOptions.first_order()`` (on the class): the paper's tube; ``options.first_order``
    (on an instance): the 0.2 name of :attr:`TubeOptions.is_first_order`, deprecated."""

    def __get__(self, instance, owner):
        if instance is None:
            return owner._paper
        warnings.warn("TubeOptions.first_order on an instance is deprecated (removed in 0.4); "
                      "use is_first_order (TubeOptions.first_order() is the paper's tube)",
                      DeprecationWarning, stacklevel=2)
        return instance.is_first_order


@dataclass(frozen=True)
class TubeOptions:
    """The tube of a robust plan (docs/architecture.md, "Glossary"; :mod:`sqp_robust.tubes`).

    ``TubeOptions()`` is the contact-robust tube, the default everywhere (a problem file
    without ``tube``, an object's missing keys); :meth:`first_order` is the paper's
    first-order tube at the RK4 sub-step points alone (eqs. 6–7).  Its parts:
    ``between_points``: check points inside every sub-step, at fractions j/(n+1);
    ``event_timing``: the robust constraints on the extended branches (eqs. 18–20) over the
    switch-time window τ ± ρ_τ (eq. 15), at fractions j/``window_points`` of ρ_τ;
    ``radius_scale``: every constraint radius multiplied by this (≥ 1: a uniform back-off for
    the terms beyond first order); ``second_order``: the second-order back-off
    β = ½ max(0, −λ_min(D H_c D)) of the constraint's curvature in p, updated inside the
    iteration until it settles (:mod:`sqp_robust.solver.backoff`); ``scenarios``: scenario
    refinement — the worst cases that a search of the set finds on the true system become
    constraint rows, re-solved until none fails (:mod:`sqp_robust.solver.refinement`);
    ``impact_cone``: the constraints of every planned impact's transition (the friction cone
    of its impulse Λ, issue 37) as rows tightened by their tube
    (:mod:`sqp_robust.tubes.impact_rows`), and checked by the replay; ``early_branch``: the
    construction of an event-timing window's early side, ``"post_backward"`` (the post mode
    run backwards from the reset state, eqs. 18–20) or ``"reset_forward"`` (the ante branch
    reset at τ − φρ_τ, eq. 12 and the touchdown state's sensitivity: the early system just
    after its own touchdown, :func:`sqp_robust.tubes.continuous.reset_forward_branch`);
    either is the contact-robust tube (:attr:`name`).  In a problem file:
    ``"tube": {"norm": "ellipsoid", …}``; ``"tube": "ellipsoid"`` (a norm alone) is the
    paper's tube.
    """

    between_points: int = 3
    event_timing: bool = True
    window_points: int = 4
    radius_scale: float = 1.0
    second_order: bool = True
    scenarios: bool = False
    impact_cone: bool = True
    early_branch: str = "post_backward"

    first_order = _FirstOrder()

    def __post_init__(self):
        if self.early_branch not in EARLY_BRANCHES:
            raise ValueError(f"early_branch: expected one of {', '.join(EARLY_BRANCHES)}, "
                             f"got {self.early_branch!r}")

    @classmethod
    def _paper(cls) -> "TubeOptions":
        """The paper's first-order tube: c ≥ ρ_c at the RK4 sub-step points alone."""
        return cls(between_points=0, event_timing=False, second_order=False, impact_cone=False)

    @property
    def is_first_order(self) -> bool:
        """Whether these are the paper's first-order tube's options (whatever
        ``early_branch`` says: without event-timing windows there is no early side)."""
        return replace(self, early_branch=TubeOptions.early_branch) == TubeOptions._paper()

    @property
    def name(self) -> str:
        """``first-order``, ``contact-robust`` (scenario refinement and the radius scale
        aside) or ``custom`` (some of the contact-robust tube's parts)."""
        if self.is_first_order:
            return "first-order"
        if replace(self, scenarios=False, radius_scale=1.0,
                   early_branch=TubeOptions.early_branch) == TubeOptions():
            return "contact-robust"
        return "custom"

    @classmethod
    def contact_robust(cls) -> "TubeOptions":
        """The contact-robust tube (``TubeOptions()``)."""
        return cls()

    @property
    def between_fractions(self) -> tuple[float, ...]:
        n = self.between_points
        return tuple((j + 1) / (n + 1) for j in range(n))

    @property
    def window_fractions(self) -> tuple[float, ...]:
        n = self.window_points if self.event_timing else 0
        return tuple((j + 1) / n for j in range(n))


# the ``tube`` of a problem file that names none: the contact-robust tube
CONTACT_ROBUST_TUBE = {"norm": "ellipsoid", **{
    k: getattr(TubeOptions(), k) for k in ("between_points", "event_timing", "window_points",
                                            "second_order", "impact_cone")}}


@dataclass(frozen=True)
class FeedbackSpec:
    """A tracking law u = u_ff + K (x_ref − x) around the plan (paper eqs. 2, 4).

    ``kind`` is ``"lqr"`` (time-varying LQR along the nominal trajectory, recomputed every SQP
    iteration from ``state_weights`` and ``input_weights``) or ``"gain"`` (a constant K per
    mode, ``gains``: mode → (n_u, n_x); modes not listed are open loop).
    """

    kind: str
    state_weights: Optional[np.ndarray] = None
    input_weights: Optional[np.ndarray] = None
    gains: tuple[tuple[str, np.ndarray], ...] = ()

    def gain_of(self, mode: str) -> Optional[np.ndarray]:
        return dict(self.gains).get(mode)

    def to_json(self) -> dict:
        if self.kind == "lqr":
            return {"type": "lqr", "state_weights": self.state_weights.tolist(),
                    "input_weights": self.input_weights.tolist()}
        return {"type": "gain", "gains": {m: K.tolist() for m, K in self.gains}}


@dataclass(frozen=True)
class Problem:
    """A validated planning problem (see ``docs/problem-format.md``).

    ``model_override`` is a compiled model of the user's own (``--model-file``); when set,
    :meth:`compiled_model` returns it instead of the built-in model named ``model``.  It is
    not serialised and not compared.
    """

    name: str
    model: str
    modes: tuple[ModeSpec, ...]
    x0: np.ndarray
    p_nominal: np.ndarray
    delta_max: np.ndarray
    terminal_weights: np.ndarray
    terminal_target: np.ndarray
    constraints: tuple[ConstraintSpec, ...]
    substeps: int = 4
    tube: str = "ellipsoid"
    missed_contact_failure: str = "missed_touchdown"
    solver: SolverOptions = field(default_factory=SolverOptions)
    description: str = ""
    model_override: Optional[CompiledModel] = field(default=None, compare=False, repr=False)
    feedback: Optional[FeedbackSpec] = None
    x0_delta: Optional[np.ndarray] = None     # initial-state uncertainty half-widths (Remark 2)
    input_tubes: bool = True                  # tighten input bounds by ρ_u under feedback
    tube_options: TubeOptions = field(default_factory=TubeOptions)

    @property
    def tube_json(self):
        """The ``tube`` entry of the problem file: the norm, or an object with the options."""
        if self.tube_options.is_first_order:
            return self.tube
        return {"norm": self.tube, **{k: getattr(self.tube_options, k)
                                      for k in TubeOptions.__dataclass_fields__}}

    @property
    def mode_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.modes)

    def compiled_model(self) -> CompiledModel:
        if self.model_override is not None:
            return self.model_override
        return load_model(self.model)

    def with_solver(self, **changes) -> "Problem":
        return replace(self, solver=replace(self.solver, **changes))

    def first_order(self) -> "Problem":
        """The problem with the paper's first-order tube alone (eqs. 6–7 at the sub-step
        points; the norm kept): the baseline of the contact-robust tube options."""
        return replace(self, tube_options=TubeOptions.first_order())

    def to_json(self) -> dict:
        """The problem as a JSON-ready dict (round-trips through :func:`problem_from_dict`)."""
        return {
            "name": self.name, "model": self.model, "description": self.description,
            "x0": self.x0.tolist(), "substeps": self.substeps, "tube": self.tube_json,
            "parameters": {"nominal": self.p_nominal.tolist(),
                           "delta_max": self.delta_max.tolist()},
            "terminal_cost": {"weights": self.terminal_weights.tolist(),
                              "target": self.terminal_target.tolist()},
            "modes": [{"name": m.name, "intervals": m.intervals, "dt_bounds": list(m.dt_bounds),
                       "input_lower": m.u_lower.tolist(), "input_upper": m.u_upper.tolist(),
                       "input_weights": m.input_weights.tolist(),
                       "initial_guess": {"u": m.guess_u.tolist(), "dt": m.guess_dt}}
                      for m in self.modes],
            "constraints": [{"mode": c.mode, "name": c.name, "robust": c.tightened,
                             "failure": c.failure} for c in self.constraints],
            "missed_contact_failure": self.missed_contact_failure,
            "solver": {k: getattr(self.solver, k) for k in SolverOptions.__dataclass_fields__},
            **({"feedback": self.feedback.to_json()} if self.feedback else {}),
            **({"initial_state_uncertainty": {"delta_max": self.x0_delta.tolist()}}
               if self.x0_delta is not None else {}),
            "input_tubes": self.input_tubes,
        }


"""Numerical face of a model: the generated NumPy module wrapped per mode and transition.

Following Crocoddyl's split, a :class:`CompiledModel` holds what is fixed (dimensions, names,
the generated functions); each evaluation returns a fresh :class:`~sqp_robust.model.
evaluation.Evaluation` (value, first and second derivatives in y = (x, u, p, t)).  No SymPy
is imported at run time.  How a mode's dynamics and a transition's reset are evaluated is
their *kind* (:mod:`sqp_robust.compiled.kinds`: explicit or Lagrangian dynamics; explicit,
identity or plastic-impact resets); an unknown kind is refused when the model is loaded.
"""

from __future__ import annotations

import functools
import importlib
from types import ModuleType
from typing import Optional

import numpy as np

from sqp_robust.compiled.evaluation import Evaluation, compose, group
from sqp_robust.compiled.kinds import dynamics_kind, reset_kind
from sqp_robust.models import BUILTIN_MODELS, UnknownModelError

__all__ = ["CompiledMode", "CompiledModel", "CompiledTransition", "Evaluation", "load_model"]


class CompiledMode:
    """Dynamics and constraints of one mode, evaluated from the generated code."""

    def __init__(self, model: "CompiledModel", index: int, meta: dict, module: ModuleType):
        self.model = model
        self.index = index
        self.name: str = meta["name"]
        self.kind: str = meta["kind"]
        self.constraint_names: tuple[str, ...] = tuple(meta["constraints"])
        self.contacts: tuple[str, ...] = tuple(meta["contacts"])
        self.force_names: tuple[str, ...] = tuple(meta["forces"])
        self._c = group(module, f"{self.name}_c")
        self.field = dynamics_kind(self.kind, f"model {model.name}, mode {self.name}")(self,
                                                                                      module)

    @property
    def n_lambda(self) -> int:
        return len(self.force_names)

    # -- a Lagrangian mode's pieces (the plastic reset and the tests use them) -----------
    def _lagrangian(self):
        if self.field.kind != "lagrangian":
            raise TypeError(f"mode {self.name} has {self.kind} dynamics: no mass matrix or "
                            "contact Jacobian")
        return self.field

    def mass_matrix(self, y: np.ndarray, order: int) -> Evaluation:
        return self._lagrangian().mass_matrix(y, order)

    def contact_jacobian(self, y: np.ndarray, order: int) -> Evaluation:
        return self._lagrangian().contact_jacobian(y, order)

    def kkt_matrix(self, y: np.ndarray, order: int) -> Evaluation:
        return self._lagrangian().kkt_matrix(y, order)

    # -- the interface the simulator uses -------------------------------------------------
    def dynamics(self, y: np.ndarray, order: int = 0, kkt=None
                 ) -> tuple[Evaluation, Optional[Evaluation]]:
        """(ẋ, λ): the vector field and, for Lagrangian modes with contacts, the contact forces.
        ``kkt``: the compiled contact KKT derivatives for a Lagrangian mode
        (``sqp_robust.kernels.kkt_solver()``; ignored by the other kinds)."""
        if kkt is not None and self.field.kind == "lagrangian":
            return self.field.dynamics(y, order, kkt)
        return self.field.dynamics(y, order)

    def forces(self, y: np.ndarray, order: int,
               forces: Optional[Evaluation] = None) -> Evaluation:
        """λ(y) to ``order`` in y: ``forces`` when it carries the derivatives asked for, else
        evaluated (the KKT solve of the dynamics)."""
        if forces is None or (order >= 1 and forces.jac is None) or \
                (order >= 2 and forces.hess is None):
            forces = self.dynamics(y, order)[1]
        return forces

    def constraints(self, y: np.ndarray, order: int = 0,
                    forces: Optional[Evaluation] = None) -> Evaluation:
        """The mode's constraint functions at y (…, n_y) with derivatives in y."""
        if not self.contacts:
            return self._c(y, order)
        forces = self.forces(y, order, forces)
        outer = self._c(np.concatenate([y, forces.value], axis=-1), order)
        return compose(outer, forces, self.model.n_y, order)


class CompiledTransition:
    """Guard and reset map of one transition, evaluated from the generated code."""

    def __init__(self, model: "CompiledModel", meta: dict, module: ModuleType):
        self.model = model
        self.source: str = meta["source"]
        self.target: str = meta["target"]
        self.reset_kind: str = meta["reset"]
        # a plastic impact's own constraints c(y⁻, Λ) and the names of Λ (none: no group)
        self.constraint_names: tuple[str, ...] = tuple(meta.get("constraints", ()))
        self.impulse_names: tuple[str, ...] = tuple(meta.get("impulses", ()))
        # a guard on the source mode's contact forces: g(y, λ(y)) (a liftoff guard foot_Fz)
        self.guard_uses_forces: bool = bool(meta.get("guard_forces", False))
        stem = f"{self.source}_to_{self.target}"
        self._guard = group(module, f"{stem}_guard")
        self._c = group(module, f"{stem}_c") if self.constraint_names else None
        self._reset = reset_kind(self.reset_kind, f"model {model.name}, transition "
                                                  f"{self.source}->{self.target}")(self, module)

    def guard(self, y: np.ndarray, order: int = 0,
              forces: Optional[Evaluation] = None) -> Evaluation:
        """g(y) as a scalar per batch point: value (…,), jac (…, n_y), hess (…, n_y, n_y).

        A guard on contact forces is g(y, λ(y)) with λ the source mode's KKT forces, composed
        with their first and second derivatives in y as :meth:`CompiledMode.constraints` does
        (so g_x includes ∂λ/∂x in eqs. 12–15); ``forces``: λ at y if already evaluated."""
        ev = self._guard_composed(y, order, forces) if self.guard_uses_forces \
            else self._guard(y, order)
        return Evaluation(ev.value[..., 0], None if ev.jac is None else ev.jac[..., 0, :],
                          None if ev.hess is None else ev.hess[..., 0, :, :])

    def _guard_composed(self, y: np.ndarray, order: int,
                        forces: Optional[Evaluation]) -> Evaluation:
        forces = self.model.mode(self.source).forces(y, order, forces)
        outer = self._guard(np.concatenate([y, forces.value], axis=-1), order)
        return compose(outer, forces, self.model.n_y, order)

    def reset(self, y: np.ndarray, order: int = 0) -> Evaluation:
        """x⁺ = T(y⁻) with derivatives in y⁻ = (x⁻, u⁻, p, t)."""
        return self._reset(y, order)

    def impulse(self, y: np.ndarray, order: int = 0) -> Evaluation:
        """The impact impulse Λ (…, n_λ) of a plastic impact at y⁻, with derivatives in y⁻
        (:meth:`~sqp_robust.compiled.kinds.lagrangian.PlasticReset.impulse`)."""
        if not hasattr(self._reset, "impulse"):
            raise TypeError(f"transition {self.source}->{self.target} has a {self.reset_kind} "
                            "reset: no impact impulse")
        return self._reset.impulse(y, order)

    def constraints(self, y: np.ndarray, order: int = 0) -> Evaluation:
        """The transition's constraints c(y⁻, Λ(y⁻)) at y⁻ (…, n_y), derivatives in y⁻."""
        if self._c is None:
            return Evaluation(np.zeros(y.shape[:-1] + (0,)),
                              *([np.zeros(y.shape[:-1] + (0,) + (y.shape[-1],) * k)
                                 for k in (1, 2)][:order]))
        impulse = self.impulse(y, order)
        outer = self._c(np.concatenate([y, impulse.value], axis=-1), order)
        return compose(outer, impulse, self.model.n_y, order)


class CompiledModel:
    """A generated model module with its modes and transitions, ready to evaluate."""

    def __init__(self, module: ModuleType):
        meta = module.META
        self.module = module
        self.name: str = meta["name"]
        self.description: str = meta["description"]
        self.state_names: tuple[str, ...] = tuple(meta["states"])
        self.input_names: tuple[str, ...] = tuple(meta["inputs"])
        self.parameter_names: tuple[str, ...] = tuple(meta["parameters"])
        self.nominal_parameters = np.array(meta["nominal_parameters"], dtype=float)
        # {name: unit} of states, inputs, parameters, constraints (code generated before units
        # existed has none)
        self.units: dict[str, str] = dict(meta.get("units", {}))
        self.n_q: int = meta["n_q"]
        self.n_x, self.n_u, self.n_p = (len(self.state_names), len(self.input_names),
                                        len(self.parameter_names))
        self.n_y = self.n_x + self.n_u + self.n_p + 1
        self.modes = tuple(CompiledMode(self, i, m, module) for i, m in enumerate(meta["modes"]))
        self.transitions = tuple(CompiledTransition(self, t, module) for t in meta["transitions"])

    # y-vector layout -----------------------------------------------------------------
    @property
    def x_slice(self) -> slice:
        return slice(0, self.n_x)

    @property
    def u_slice(self) -> slice:
        return slice(self.n_x, self.n_x + self.n_u)

    @property
    def p_slice(self) -> slice:
        return slice(self.n_x + self.n_u, self.n_x + self.n_u + self.n_p)

    @property
    def t_index(self) -> int:
        return self.n_y - 1

    def stack(self, x, u, p, t) -> np.ndarray:
        """y = (x, u, p, t) broadcast over leading batch axes."""
        x, u, p = (np.asarray(a, dtype=float) for a in (x, u, p))
        t = np.asarray(t, dtype=float)
        lead = x.shape[:-1]
        if u.shape[:-1] == lead and p.shape[:-1] == lead and t.shape == lead:
            return np.concatenate([x, u, p, t[..., None]], axis=-1)   # the replay's case
        lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1], p.shape[:-1], t.shape)
        # filled by slices: the values of the broadcast parts concatenated, one array
        y = np.empty(lead + (x.shape[-1] + u.shape[-1] + p.shape[-1] + 1,))
        n_x, n_xu = x.shape[-1], x.shape[-1] + u.shape[-1]
        y[..., :n_x], y[..., n_x:n_xu] = x, u
        y[..., n_xu:-1], y[..., -1] = p, t
        return y

    def mode(self, name: str) -> CompiledMode:
        for mode in self.modes:
            if mode.name == name:
                return mode
        raise KeyError(f"model {self.name} has no mode {name!r} "
                       f"(modes: {', '.join(m.name for m in self.modes)})")

    def transition(self, source: str, target: str) -> CompiledTransition:
        for tr in self.transitions:
            if tr.source == source and tr.target == target:
                return tr
        raise KeyError(f"model {self.name} has no transition {source} -> {target}")


def load_model(name: str) -> CompiledModel:
    """The compiled built-in model ``name`` (imports only its generated NumPy module; one
    :class:`CompiledModel` per process — it is read-only, and a solve asks for it often)."""
    if name not in BUILTIN_MODELS:
        raise UnknownModelError(name)
    return _builtin_model(name)


@functools.lru_cache(maxsize=None)
def _builtin_model(name: str) -> CompiledModel:
    return CompiledModel(importlib.import_module(f"sqp_robust.models.generated.{name}"))

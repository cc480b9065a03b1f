"""Explicit dynamics ẋ = f(x, u, p, t), and the resets that are functions: T(x, u, p, t) or x."""

from __future__ import annotations

from types import ModuleType
from typing import Optional

import numpy as np

from sqp_robust.compiled.evaluation import Evaluation, group


class ExplicitField:
    """ẋ = f(y): the generated group ``<mode>_f``; no contact forces."""

    kind = "explicit"
    has_contact_forces = False

    def __init__(self, mode, module: ModuleType):
        self._f = group(module, f"{mode.name}_f")

    def dynamics(self, y: np.ndarray, order: int) -> tuple[Evaluation, Optional[Evaluation]]:
        return self._f(y, order), None


class ExplicitReset:
    """x⁺ = T(y⁻): the generated group ``<source>_to_<target>_reset``."""

    kind = "explicit"

    def __init__(self, transition, module: ModuleType):
        self._reset = group(module, f"{transition.source}_to_{transition.target}_reset")

    def __call__(self, y: np.ndarray, order: int) -> Evaluation:
        return self._reset(y, order)


class IdentityReset:
    """x⁺ = x⁻."""

    kind = "identity"

    def __init__(self, transition, module: ModuleType):
        self.n_x = transition.model.n_x

    def __call__(self, y: np.ndarray, order: int) -> Evaluation:
        n_x, n_y = self.n_x, y.shape[-1]
        lead = y.shape[:-1]
        jac = hess = None
        if order >= 1:
            jac = np.zeros(lead + (n_x, n_y))
            jac[..., np.arange(n_x), np.arange(n_x)] = 1.0
        if order >= 2:
            hess = np.zeros(lead + (n_x, n_y, n_y))
        return Evaluation(y[..., :n_x].copy(), jac, hess)

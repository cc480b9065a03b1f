"""Kinds are types: an unknown dynamics kind, reset kind or integrator fails loudly."""

import copy
import types

import pytest

from sqp_robust.compiled.model import CompiledModel, load_model
from sqp_robust.compiled.kinds import DYNAMICS_KINDS, RESET_KINDS, UnknownKindError
from sqp_robust.replays.options import Integrator, IntegratorOptions


def _module_with(meta_change):
    """A copy of the SLIP's generated module whose META is changed by ``meta_change``."""
    source = load_model("slip_hopper").module
    module = types.ModuleType("fake_generated")
    module.__dict__.update({k: v for k, v in vars(source).items() if not k.startswith("__")})
    module.META = copy.deepcopy(source.META)
    meta_change(module.META)
    return module


def test_the_generated_kinds_are_known():
    for name in ("bouncing_ball", "slip_hopper", "planar_quadruped"):
        model = load_model(name)
        assert all(m.kind in DYNAMICS_KINDS and m.field.kind == m.kind for m in model.modes)
        assert all(t.reset_kind in RESET_KINDS for t in model.transitions)


def test_an_unknown_dynamics_kind_is_refused_naming_it():
    module = _module_with(lambda meta: meta["modes"][1].update(kind="hamiltonian"))
    with pytest.raises(UnknownKindError, match=r"mode stance: unknown dynamics kind "
                                               r"'hamiltonian' \(known: explicit, lagrangian, rigid3d\)"):
        CompiledModel(module)


def test_an_unknown_reset_kind_is_refused_naming_it():
    module = _module_with(lambda meta: meta["transitions"][0].update(reset="elastic"))
    with pytest.raises(UnknownKindError, match=r"transition flight->stance: unknown reset "
                                               r"kind 'elastic'"):
        CompiledModel(module)


def test_a_lagrangian_piece_of_an_explicit_mode_is_a_clear_error():
    with pytest.raises(TypeError, match="explicit dynamics: no mass matrix"):
        load_model("slip_hopper").mode("stance").mass_matrix(None, 0)


def test_integrators_are_an_enum_and_an_unknown_one_is_refused():
    assert IntegratorOptions().integrator is Integrator.DOPRI5 and IntegratorOptions().is_dopri5
    assert Integrator.ACCURATE is Integrator.DOPRI5 and Integrator.PLAN is Integrator.RK4_GRID
    assert Integrator.DOPRI5 == "accurate" and Integrator.RK4_GRID == "plan"   # CLI, JSON
    with pytest.warns(DeprecationWarning, match="use IntegratorOptions.is_dopri5"):
        assert IntegratorOptions().accurate
    with pytest.warns(DeprecationWarning, match=r"use IntegratorOptions.rk4_grid\(\)"):
        assert IntegratorOptions.plan_grid() == IntegratorOptions.rk4_grid()
    plan = IntegratorOptions("plan")
    assert plan.integrator is Integrator.RK4_GRID and plan == IntegratorOptions.rk4_grid()
    assert plan.integrator == "plan" and plan.to_json() == {"integrator": "plan"}
    with pytest.raises(ValueError, match="integrator must be one of accurate, plan"):
        IntegratorOptions("euler")

"""Generated code: derivatives against central finite differences, determinism, speed."""

import importlib

import numpy as np
import pytest

from sqp_robust.codegen import build_model, generate_source
from sqp_robust.models import BUILTIN_MODELS

EXPLICIT = ["bouncing_ball", "slip_hopper"]


def _groups(module):
    return sorted(name for name in dir(module)
                  if callable(getattr(module, name)) and hasattr(module, name + "_jac")
                  and hasattr(module, name + "_hess"))


@pytest.mark.parametrize("name", sorted(BUILTIN_MODELS))
def test_generated_jacobians_and_hessians_match_finite_differences(name):
    module = importlib.import_module(f"sqp_robust.models.generated.{name}")
    rng = np.random.default_rng(0)
    n_args = len(module.ARGUMENTS)
    # constraint groups of Lagrangian modes also take the contact forces λ, those of a
    # plastic impact its impulses Λ
    extra_arguments = {f"{m['name']}_c": len(m["forces"]) for m in module.META["modes"]}
    extra_arguments.update({f"{t['source']}_to_{t['target']}_c": len(t.get("impulses", ()))
                            for t in module.META["transitions"]})
    for group in _groups(module):
        f, jac, hess = (getattr(module, group + s) for s in ("", "_jac", "_hess"))
        width = n_args + extra_arguments.get(group, 0)
        y = rng.uniform(0.5, 1.5, size=(2, width))
        h = 1e-6
        J, H = jac(y), hess(y)
        for k in range(y.shape[1]):
            e = np.zeros(y.shape[1])
            e[k] = h
            np.testing.assert_allclose(J[..., k], (f(y + e) - f(y - e)) / (2 * h),
                                       rtol=1e-6, atol=1e-6, err_msg=f"{group} d/dy{k}")
            np.testing.assert_allclose(H[..., k], (jac(y + e) - jac(y - e)) / (2 * h),
                                       rtol=1e-6, atol=1e-6, err_msg=f"{group}_hess d/dy{k}")


@pytest.mark.parametrize("name", EXPLICIT)
def test_generation_is_deterministic(name):
    first = generate_source(build_model(name))
    assert generate_source(build_model(name)) == first
    assert "DO NOT EDIT BY HAND" in first and f"sqp-robust codegen {name}" in first


def test_committed_code_is_current():
    from sqp_robust.codegen import regenerate

    for name in BUILTIN_MODELS:
        assert regenerate(name, check=True), f"{name}: run `sqp-robust codegen {name}`"


def test_identical_groups_are_printed_once():
    """A group identical across modes (the quadruped's M and Q) is one function, aliased."""
    from sqp_robust.models.generated import planar_quadruped as gen

    for group in ("M", "Q"):
        for mode in ("front_stance", "double_stance"):
            for suffix in ("", "_jac", "_hess"):
                assert getattr(gen, f"{mode}_{group}{suffix}") is getattr(gen, f"flight_{group}{suffix}")
    source = generate_source(build_model("planar_quadruped"))
    assert source.count("def flight_M(") == 1 and "def front_stance_M(" not in source

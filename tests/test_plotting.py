"""Figures (sqp_robust.plotting): panels grouped by constraint family, legs coloured, titles
that say which plan is which, a page-sized PNG."""

import struct

import pytest

from sqp_robust import plotting
from sqp_robust.problem.loading import load_problem
from sqp_robust.solver.api import solve


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


@pytest.mark.parametrize("name, family, leg", [
    ("front_Fz", "Fz", "front"), ("rear_Fz", "Fz", "rear"),
    ("front_slip_pos", "slip", "front"), ("rear_slip_neg", "slip", "rear"),
    ("rear_height", "height", "rear"), ("F_z", "F_z", ""), ("z", "z", ""),
    ("tau_alpha_f", "tau_alpha_f", "front"), ("tau_beta_r", "tau_beta_r", "rear")])
def test_constraint_families_and_legs(name, family, leg):
    assert plotting.family_of(name) == family and plotting.leg_of(name) == leg


def test_the_title_says_which_plan_is_which():
    results = [{"problem": "slip_hopper", "formulation": "nominal"},
               {"problem": "slip_hopper", "formulation": "robust"}]
    reports = [{"failed": 98, "samples": 100}, {"failed": 0, "samples": 100}]
    assert plotting.plan_title(results, reports) == \
        "slip_hopper  —  baseline 98/100 failed, robust 0/100 failed"


@pytest.fixture(scope="module")
def slip_plans():
    problem = load_problem("slip_hopper")
    return [solve(problem, f).to_json() for f in ("nominal", "robust")]


def test_plan_figure_fits_a_page(slip_plans):
    width, height = png_size(plotting.render(slip_plans))
    assert width <= plotting.PAGE_WIDTH * 110 + 1           # 7.2 in at 110 dpi
    assert height <= 9.0 * 110                               # fits a page


def test_friction_and_force_panels_come_first():
    results = [{"constraints": [{"name": n} for n in
                                ("rear_height", "front_Fz", "front_slip_pos", "front_slip_neg",
                                 "rear_Fz", "rear_slip_pos", "rear_slip_neg")]}]
    families = plotting.constraint_families(results)
    assert list(families) == ["Fz", "slip", "height"]
    assert families["slip"] == ["front_slip_pos", "front_slip_neg", "rear_slip_pos",
                                "rear_slip_neg"]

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
        "slip_hopper  —  nominal 98/100 failed, first-order 0/100 failed"
    results[1]["tube"] = {"norm": "ellipsoid", "between_points": 3}
    assert plotting.plan_title(results, reports) == \
        "slip_hopper  —  nominal 98/100 failed, contact-robust 0/100 failed"


@pytest.fixture(scope="module")
def slip_plans(solved):
    return [solved("slip_hopper", f).to_json() for f in ("nominal", "robust")]


def test_plan_figure_fits_a_page(slip_plans):
    width, height = png_size(plotting.render(slip_plans))
    assert width <= (plotting.PAGE_WIDTH + 1.2) * plotting.DPI + 1    # a page and its legends
    assert height <= plotting.PAGE_HEIGHT * plotting.DPI + 1


def test_friction_and_force_panels_come_first():
    results = [{"constraints": [{"name": n} for n in
                                ("rear_height", "front_Fz", "front_slip_pos", "front_slip_neg",
                                 "rear_Fz", "rear_slip_pos", "rear_slip_neg")]}]
    families = plotting.constraint_families(results)
    assert list(families) == ["Fz", "slip", "height"]
    assert families["slip"] == ["front_slip_pos", "front_slip_neg", "rear_slip_pos",
                                "rear_slip_neg"]


# ---------------------------------------------------------------------------------------
# figures a paper would print (issue 24, items 6 and 7)

import json  # noqa: E402
import re  # noqa: E402
from pathlib import Path  # noqa: E402


from sqp_robust.analysis.montecarlo import monte_carlo  # noqa: E402
from sqp_robust.analysis.prediction import sensitivity_report  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
DATA = Path(__file__).parents[1] / "data"
UNIT = re.compile(r"\[[^\]]+\]$")


def _long_side(png: bytes) -> int:
    return max(png_size(png))


def _assert_print_ready(fig):
    """Every visible panel: x and y label with a unit; every legend outside every panel."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    panels = [ax for ax in fig.get_axes() if ax.get_visible() and ax.get_lines()]
    boxes = [ax.get_window_extent(renderer) for ax in panels]
    labelled_y = [ax for ax in panels if ax.get_ylabel()]
    assert labelled_y, "no y labels"
    for ax in labelled_y:
        assert UNIT.search(ax.get_ylabel().replace("\n", " ")), ax.get_ylabel()
    for ax in panels:
        if ax.get_xlabel():
            assert UNIT.search(ax.get_xlabel()), ax.get_xlabel()
    legends = [ax.get_legend() for ax in fig.get_axes() if ax.get_legend()] + fig.legends
    for legend in legends:
        box = legend.get_window_extent(renderer)
        for panel in boxes:
            assert not box.overlaps(panel), f"a legend covers a panel ({legend.texts[0]})"


@pytest.fixture(scope="module")
def hopper():
    from sqp_robust.model.usermodel import load_model_file

    model = load_model_file(DATA / "two_mass_hopper.py")
    problem = load_problem(DATA / "two_mass_hopper.json", model=model)
    plans = [solve(problem, f) for f in ("nominal", "robust")]
    reports = [monte_carlo(problem, p.to_json(), samples=20, progress=False, self_check=False)
               for p in plans]
    return [p.to_json() for p in plans], [r.to_json() for r in reports]


def test_a_user_model_plots_its_states_with_the_units_it_declares(hopper):
    results, reports = hopper
    assert results[0]["units"]["z_b"] == "m" and results[0]["units"]["F_ground"] == "N"
    fig = plotting.draw_plan(results, reports)
    labels = [ax.get_ylabel().replace("\n", " ") for ax in fig.get_axes() if ax.get_ylabel()]
    assert labels[:3] == ["input [N]", "z_b, z_f [m]", "zdot_b, zdot_f [m/s]"]
    assert "F_ground [N]" in labels and "stroke [m]" in labels and "overload [N]" in labels
    _assert_print_ready(fig)
    assert _long_side(plotting.plan_figure(results, reports)) <= plotting.MAX_PIXELS


def test_units_of_a_user_model_are_validated():
    import sympy as sp

    from sqp_robust.model import ExplicitDynamics, Mode, ModelError, make_model

    x, v = sp.symbols("x v")

    def build(units):
        return make_model("m", states=[x, v], inputs=[], parameters=[],
                          modes=[Mode("a", ExplicitDynamics(sp.Matrix([v, -x])),
                                      (("gap", x),))], transitions=[], units=units)

    assert build({"x": "m", "gap": "m"}).unit("gap") == "m"
    with pytest.raises(ModelError, match=r"units\['y'\]: not a state, input, parameter or "
                                         r"constraint of the model \(those are: x, v, gap\)"):
        build({"y": "m"})
    with pytest.raises(ModelError, match=r"units\['x'\] must be a non-empty string"):
        build({"x": ""})


def test_builtin_plans_sensitivity_and_sweep_figures_fit_and_are_labelled(slip_plans):
    problem = load_problem("slip_hopper")
    reports = [monte_carlo(problem, p, samples=10, progress=False, self_check=False).to_json()
               for p in slip_plans]
    fig = plotting.draw_plan(slip_plans, reports)
    _assert_print_ready(fig)
    assert [ax.get_title().splitlines()[0] for ax in fig.get_axes()[:2]] == \
        ["nominal (baseline)", "robust, contact-robust tube"]
    ball = sensitivity_report("bouncing_ball", [[0.8, 0.95, -0.02], [1.2, 1.05, 0.02]]).to_json()
    fig = plotting.draw_sensitivity(ball)
    _assert_print_ready(fig)
    texts = {t.get_text(): h for t, h in zip(fig.legends[0].texts, fig.legends[0].legend_handles)}
    first = texts["p̄1 = (force_scale 0.8, restitution 0.95, surface_height -0.02)"]
    second = texts["p̄2 = (force_scale 1.2, restitution 1.05, surface_height 0.02)"]
    assert first.get_color() != second.get_color()        # the two perturbations differ
    for data in (slip_plans, ball):
        assert _long_side(plotting.render(data)) <= plotting.MAX_PIXELS


def test_the_sweep_figure_merges_labels_that_would_overprint():
    table = json.loads((REPO / "benchmarks/results/scale_out/sweep_slip.json").read_text())
    fig = plotting.draw_sweep(table)
    _assert_print_ready(fig)
    (ax,) = fig.get_axes()
    assert ax.get_ylabel() == "plan cost J (input and terminal terms) [–]"
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    notes = [t for t in ax.texts]
    assert "×0.5 … ×2.5 (5 points)" in [t.get_text() for t in notes]      # the nominal plans
    boxes = [t.get_window_extent(renderer) for t in notes]
    for i, a in enumerate(boxes):
        assert ax.get_window_extent(renderer).contains(a.x1 - 1, a.y0 + 1)
        for b in boxes[i + 1:]:
            assert not a.overlaps(b)
    assert _long_side(plotting.sweep_figure(table)) <= plotting.MAX_PIXELS


def test_the_touchdown_figure_is_a_grid_within_the_pixel_limit():
    problem = load_problem("slip_hopper")
    plan = solve(problem.first_order(), "robust")
    png = plotting.touchdown_figure(problem, plan.z, samples=5)
    width, height = png_size(png)
    assert max(width, height) <= plotting.MAX_PIXELS


def test_every_figure_in_docs_is_referenced_and_every_reference_exists():
    figures = {p.name for p in (REPO / "docs" / "figures").glob("*.png")}
    texts = [(REPO / "README.md").read_text()] + [p.read_text() for p in
                                                  (REPO / "docs").glob("*.md")]
    referenced = {m for text in texts for m in re.findall(r"figures/([\w.-]+\.png)", text)}
    assert figures and figures <= referenced, f"orphans: {sorted(figures - referenced)}"
    assert referenced <= figures, f"missing: {sorted(referenced - figures)}"
    script = (REPO / "examples" / "figures.py").read_text()
    for name in figures:                      # each one regenerated by examples/figures.py
        assert f'"{name}"' in script, name


# ---------------------------------------------------------------------------------------
# issue 34, item 15: what `make demo` shows

def test_inputs_of_different_units_never_share_an_axis(slip_plans):
    """A force [N] and a leg angle [rad]: two input panels, each with its unit."""
    import copy

    res = copy.deepcopy(slip_plans[0])
    for mode in res["modes"]:
        mode["u"] = [list(u) + [0.1] for u in mode["u"]]
    res["inputs"] = list(res["inputs"]) + ["phi"]
    res["units"] = dict(res.get("units") or plotting.units_of_json(res), phi="rad")
    assert list(plotting.input_groups(res, res["units"]).values()) == [[0], [1]]
    fig = plotting.draw_plan([res])
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert "input [N]" in labels and "input [rad]" in labels
    one_unit = plotting.draw_plan([slip_plans[0]])
    assert len(fig.axes) == len(one_unit.axes) + 1


def test_the_touchdown_figure_names_its_plan(monkeypatch, solved):
    from sqp_robust.plotting import touchdown

    monkeypatch.setattr(touchdown, "png", lambda fig: fig)
    plan = solved("slip_hopper", "robust")
    label = plotting.plan_label(plan.to_json())
    fig = touchdown.touchdown_figure(plan.problem, plan.z, samples=3, plan_name=label)
    assert fig._suptitle.get_text().startswith(
        "slip_hopper, robust, contact-robust tube plan: the constraints around")


def test_the_demo_figures_show_all_three_plans(monkeypatch, solved):
    """examples/demo.py draws the nominal, the first-order and the contact-robust plan (the
    one `sqp-robust solve slip_hopper` gives), each column with its replays."""
    import importlib.util
    from pathlib import Path

    import sqp_robust as sr

    path = Path(__file__).resolve().parents[2] / "examples" / "demo.py"
    spec = importlib.util.spec_from_file_location("sqp34_demo", path)
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    rows = []
    for formulation, first_order in (("nominal", True), ("robust", True), ("robust", False)):
        result = solved("slip_hopper", formulation, first_order)
        rows.append((result, result.to_json(), {"failures": {}, "failed": 0, "samples": 0,
                                                "coverage": None}))
    drawn = []
    monkeypatch.setattr(demo, "solve_and_replay", lambda *a: rows)
    monkeypatch.setattr(demo, "write_bytes_atomic", lambda *a: None)
    monkeypatch.setattr(sr.plotting, "render", lambda data, mc=(): drawn.append((data, mc)))
    monkeypatch.setattr(sr, "sensitivity_report", lambda *a: {
        "parameters": {"names": []}, "perturbations": []})
    demo.main()
    plans, replays = drawn[0]
    assert [plotting.plan_label(p) for p in plans] == [
        "nominal (baseline)", "robust, first-order tube", "robust, contact-robust tube"]
    assert len(replays) == 3

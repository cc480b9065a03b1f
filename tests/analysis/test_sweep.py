"""Sweeps (sqp_robust.analysis.sweep, ``sqp-robust sweep``): options, intervals, the table and figure."""

import json
import subprocess
import sys

import numpy as np
import pytest

from sqp_robust.problem.loading import load_problem
from sqp_robust.analysis.sweep import SweepError, scale_uncertainty, set_field, sweep_tasks
from sqp_robust.cli.sweep import parse_numbers, parse_setting

CLI = [sys.executable, "-m", "sqp_robust"]


def test_parsing_and_setting_fields():
    assert parse_numbers("0.5,1,2", "--scale") == (0.5, 1.0, 2.0)
    assert parse_setting("x0[1]=0.2,0.25") == ("x0[1]", (0.2, 0.25))
    for text, message in (("x0[1]", "expected KEY=V1,V2"), ("x0[1]=a,b", "not a comma"),
                          ("x0[1]=nan", "finite"), ("x0-1=1", "not a field name")):
        with pytest.raises(SweepError, match=message):
            parse_setting(text)
    data = load_problem("planar_quadruped").to_json()
    set_field(data, "x0[1]", 0.3)
    set_field(data, "modes[2].intervals", 12)
    assert data["x0"][1] == 0.3 and data["modes"][2]["intervals"] == 12
    for key, value, message in (("x0[99]", 1, "no field 99"), ("mass", 1, "no field 'mass'"),
                                ("modes[0].name", 1, "holds str"),
                                ("modes[0].intervals", 2.5, "is an integer")):
        with pytest.raises(SweepError, match=message):
            set_field(data, key, value)
    before = list(data["parameters"]["delta_max"])
    scale_uncertainty(data, 1.5)
    assert np.allclose(data["parameters"]["delta_max"], 1.5 * np.array(before))


def test_sweep_points_are_the_product_of_the_axes_and_are_validated():
    data = load_problem("slip_hopper").to_json()
    tasks = sweep_tasks(data, (0.5, 2.0), [("x0[0]", (0.45, 0.5, 0.55))], samples=10)
    assert len(tasks) == 6
    assert [(t.scale, t.settings) for t in tasks[:3]] == [
        (0.5, (("x0[0]", 0.45),)), (0.5, (("x0[0]", 0.5),)), (0.5, (("x0[0]", 0.55),))]
    assert tasks[4].problem["x0"][0] == 0.5
    assert tasks[4].problem["parameters"]["delta_max"] == [0.2, 20.0]
    assert data["parameters"]["delta_max"] == [0.1, 10.0]          # the input is untouched
    with pytest.raises(SweepError, match="point scale 1, substeps=0: substeps"):
        sweep_tasks(data, (1.0,), [("substeps", (0.0,))], samples=10)


def test_cli_sweep_writes_the_table_and_figure_the_same_on_two_workers(tmp_path):
    slip = tmp_path / "slip_first_order.json"          # the paper's tube (a quick solve)
    slip.write_text(json.dumps(load_problem("slip_hopper").first_order().to_json()))

    def sweep(out, *extra):
        proc = subprocess.run(CLI + ["sweep", str(slip), "--scale", "1,2", "--set",
                                     "x0[0]=0.5,0.55", "--samples", "40", "--out", str(out),
                                     "--quiet", *extra],
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        return json.loads((out / "sweep.json").read_text())

    serial = sweep(tmp_path / "one")
    pooled = sweep(tmp_path / "two", "--workers", "2")
    png = (tmp_path / "one" / "sweep.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert serial["axes"] == {"scale": [1.0, 2.0], "x0[0]": [0.5, 0.55]}

    def results(table):
        return [{f: {k: v for k, v in p[f].items() if not k.endswith("time_s")}
                 for f in ("nominal", "robust")} for p in table["points"]]

    assert results(serial) == results(pooled)
    points = {(p["scale"], p["set"]["x0[0]"]): p for p in serial["points"]}
    for height in (0.5, 0.55):
        one, two = points[(1.0, height)], points[(2.0, height)]
        assert two["robust"]["cost"] > one["robust"]["cost"] > one["nominal"]["cost"]
        assert two["nominal"]["cost"] == pytest.approx(one["nominal"]["cost"], rel=1e-9)
        assert one["robust"]["failed"] < one["nominal"]["failed"]
        lo, hi = one["nominal"]["interval"]
        assert lo <= one["nominal"]["failure_probability"] <= hi
    # a different release height is a different plan
    assert points[(1.0, 0.5)]["robust"]["cost"] != points[(1.0, 0.55)]["robust"]["cost"]


@pytest.mark.parametrize("args, message", [
    (["--set", "x0[7]=1,2"], "--set x0[7]: the problem has no field 7 there"),
    (["--scale", "1,x"], "--scale: '1,x' is not a comma-separated list of numbers"),
    (["--formulations", "nominal,sturdy"], "--formulations: unknown 'sturdy'"),
    (["--workers", "-3"], "--workers must be a positive integer or -1"),
])
def test_cli_sweep_bad_options_are_one_line(tmp_path, capsys, args, message):
    from sqp_robust.cli import main

    out = tmp_path / "sw"
    assert main(["sweep", "slip_hopper", "--samples", "5", "--out", str(out)] + args) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sqp-robust sweep: error: ") and \
        message in lines[0], lines
    assert not out.exists()

"""``sqp-robust COMMAND --help`` describes every argument: each option and
positional has a help text, an option with a default says it, and no help text speaks of
the option's history."""

from __future__ import annotations

import argparse

import pytest

from sqp_robust.cli.parser import build_parser


def _commands():
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


@pytest.mark.parametrize("command", sorted(_commands()))
def test_every_argument_is_described(command):
    parser = _commands()[command]
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        name = "/".join(action.option_strings) or action.metavar or action.dest
        assert action.help and action.help is not argparse.SUPPRESS, \
            f"{command} {name}: no help text"
        takes_value = action.nargs != 0 and action.option_strings
        if takes_value and action.default not in (None, False, argparse.SUPPRESS) \
                and not action.required:
            assert "default" in action.help, f"{command} {name}: its default is not said"
        assert "0.1 name" not in action.help, f"{command} {name}: history in the help"


def test_plot_takes_the_model_file_as_every_command_reading_a_result():
    for command in ("montecarlo", "verify", "plot"):
        options = {o for a in _commands()[command]._actions for o in a.option_strings}
        assert "--model-file" in options, command


def test_plot_with_the_model_file(tmp_path):
    """plot --model-file: a result of that model without units gets the model's (its axes
    labelled with them)."""
    import json

    from cli_runner import run
    from user_ball import USER_MODEL, USER_PROBLEM

    model = tmp_path / "m.py"
    model.write_text(USER_MODEL.replace("nominal_parameters=[1.0, 0.9],",
                                        "nominal_parameters=[1.0, 0.9], units={'x': 'm'},"))
    (tmp_path / "p.json").write_text(json.dumps(USER_PROBLEM))
    result = tmp_path / "r.json"
    code, _, err = run(["solve", tmp_path / "p.json", "--model-file", model, "--mode",
                        "nominal", "-q", "--out", result])
    assert code == 0, err
    data = json.loads(result.read_text())
    data.pop("units", None)                               # as written before results had them
    result.write_text(json.dumps(data))
    code, _, err = run(["plot", result, "--model-file", model, "-o", tmp_path / "f.png"])
    assert code == 0 and (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG", err
    from types import SimpleNamespace

    from sqp_robust.cli.plot import with_model_units

    (filled,) = with_model_units(SimpleNamespace(model_file=str(model)), [data])
    assert filled["units"]["x"] == "m"

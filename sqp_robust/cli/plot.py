"""``sqp-robust plot``: results (and their Monte Carlo replays) or a sensitivity report to PNG."""

from __future__ import annotations

import math

from sqp_robust.cli.errors import EXIT_OK, CLIError, log, one_line
from sqp_robust.cli.inputs import read_input, user_model, within_limits
from sqp_robust.cli.output import check_out, write_file


def plot_input(path: str, data: dict, option: str) -> dict:
    """A plot input validated before any work (results.check_*), nulls as NaN for drawing."""
    from sqp_robust.problem.description import ProblemError
    from sqp_robust.results.checks import (
        check_montecarlo_json,
        check_result_arrays,
        check_sensitivity_json,
    )
    from sqp_robust.results.compat import upgrade_result_keys
    from sqp_robust.results.result_json import result_kind

    if option == "--montecarlo":
        if "trials" not in data or "failure_rate" not in data:
            raise CLIError(f"--montecarlo: {path} is not a Monte Carlo report of "
                           "`sqp-robust montecarlo`")
        check = check_montecarlo_json
    elif data.get("kind") == "sensitivity":
        check = check_sensitivity_json
    elif "status" in data and isinstance(data.get("modes"), list):
        data, check = upgrade_result_keys(data), check_result_arrays
    else:
        kind = result_kind(data)
        hint = "; solve it first (sqp-robust solve PROBLEM --out RESULT)" \
            if kind == "a problem file" else ""
        raise CLIError(f"RESULT: {path} is neither a solve result nor a sensitivity report"
                       f" ({kind}){hint}")
    try:
        check(data)
    except ProblemError as exc:
        raise CLIError(f"{option}: {path}: {exc}") from None
    if check is check_result_arrays:
        data = dict(data, cost=math.nan if data.get("cost") is None else data["cost"],
                    constraints=[nulls_as_nan(c) for c in data.get("constraints", [])],
                    input_tubes=[nulls_as_nan(c) for c in data.get("input_tubes") or []])
    return data


def nulls_as_nan(curve: dict) -> dict:
    """A constraint curve with null (a non-finite value, as written) as NaN (not drawn)."""
    return dict(curve, **{key: [math.nan if v is None else v for v in curve[key]]
                          for key in ("value", "radius")})


def with_model_units(args, data: list) -> list:
    """With ``--model-file``: the units of its model for the results of that model that do
    not carry their own (written before results had ``units``), as the other commands that
    read a result take the model file it was solved with."""
    model, _ = user_model(args)
    if model is None:
        return data
    from sqp_robust.models import units_of

    units = units_of(model)
    return [dict(d, units=units) if d.get("model") == model.name and not d.get("units") else d
            for d in data]


def cmd_plot(args) -> int:
    from sqp_robust import plotting
    from sqp_robust.common.limits import check_plot_size

    if args.output is None:
        raise CLIError("-o/--out: the figure to write is required (FIG.png)")
    if not args.output.lower().endswith(".png"):
        raise CLIError(f"-o: the figure must be a .png file, got {args.output!r}")
    check_out(args, args.output, "-o", inputs=[("RESULT", r) for r in args.result]
              + [("--montecarlo", m) for m in (args.montecarlo or [])])
    data = [read_input(path, "RESULT") for path in args.result]
    mc = [read_input(path, "--montecarlo") for path in (args.montecarlo or [])]
    if len(mc) > len(data):
        raise CLIError(f"--montecarlo: {len(mc)} reports for {len(data)} RESULT files")
    reports = [path for path, d in zip(args.result, data) if d.get("kind") == "sensitivity"]
    if reports and len(data) > 1:
        raise CLIError(f"RESULT: {reports[0]} is a sensitivity report; it is plotted alone "
                       "(give it as the only RESULT)")
    if reports and mc:
        raise CLIError("--montecarlo: a sensitivity report has no Monte Carlo replay")
    data = [plot_input(path, d, "RESULT") for path, d in zip(args.result, data)]
    data = with_model_units(args, data)
    mc = [plot_input(path, d, "--montecarlo") for path, d in zip(args.montecarlo or [], mc)]
    if not args.force:
        within_limits(check_plot_size, data, mc)
    try:
        png = plotting.render(data[0] if len(data) == 1 else data, mc)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        if args.debug:
            raise
        raise CLIError(f"cannot plot {', '.join(args.result)}: a file is malformed "
                       f"({type(exc).__name__}: {one_line(exc)})") from None
    write_file(args, args.output, png, "-o")
    log(f"wrote {args.output}")
    return EXIT_OK

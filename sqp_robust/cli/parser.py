"""The ``sqp-robust`` argument parser (one-line argument errors, exit 2)."""

from __future__ import annotations

import argparse

from sqp_robust.cli.codegen import cmd_codegen
from sqp_robust.cli.errors import EXIT_BAD_INPUT, one_line
from sqp_robust.cli.listing import cmd_list
from sqp_robust.cli.montecarlo import cmd_montecarlo
from sqp_robust.cli.mpc import add_mpc_arguments, cmd_mpc
from sqp_robust.cli.plot import cmd_plot
from sqp_robust.cli.sensitivity import cmd_sensitivity
from sqp_robust.cli.solve import cmd_solve
from sqp_robust.cli.sweep import cmd_sweep
from sqp_robust.cli.verify import add_verify_arguments, cmd_verify


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block): ``sqp-robust solve: error: …``."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {one_line(message)} "
                                  f"(see {self.prog} --help)\n")


class RenamedOption(argparse.Action):
    """An option's earlier name (``solve --mode``, ``plot --output``): still accepted, with a
    warning on stderr naming the new one, for one version (docs/CHANGELOG.md)."""

    def __init__(self, option_strings, dest, new: str = "", **kwargs):
        self.new = new
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        import sys

        print(f"{parser.prog}: warning: {option_string} is deprecated (removed in 0.4); use "
              f"{self.new}", file=sys.stderr)
        setattr(namespace, self.dest, values)


def add_output_options(p, force: str = "") -> None:
    p.add_argument("--follow-symlinks", action="store_true",
                   help="if the output is a symbolic link, replace its target (by default a "
                        "link is refused)")
    if force:
        p.add_argument("--force", action="store_true", help=force)


def add_model_file(p) -> None:
    p.add_argument("--model-file", metavar="PATH",
                   help="a Python file defining build_model() (or MODEL): a model of your own. "
                        "It is executed; problem JSON never is")


def add_backend(p) -> None:
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="worker processes on this machine (default 1: this process; -1: "
                        "every core)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the Dask distributed cluster at ADDRESS (tcp://host:8786; "
                        "needs the distributed extra, see docs/scale-out.md)")


def add_replay_options(p) -> None:
    """The montecarlo options beyond METHOD.md's contract (integrator, statistics, output)."""
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress lines (the one-line outcome and errors remain)")
    p.add_argument("--integrator", choices=["accurate", "plan"], default="accurate",
                   help="accurate: error-controlled DOPRI5 with constraints monitored between "
                        "steps (default); plan: RK4 on the plan's own grid (diagnosis)")
    p.add_argument("--rtol", type=float, help="relative tolerance of the accurate replay "
                                              "(default 1e-8)")
    p.add_argument("--atol", type=float, help="absolute tolerance (default rtol/10)")
    p.add_argument("--tolerance", type=float, help="shorthand for --rtol")
    p.add_argument("--certify", type=float, metavar="P",
                   help="replay as many samples as needed to show p_fail <= P at 95 %% "
                        "confidence if none fail (overrides --samples)")
    p.add_argument("--traces", type=int, default=100, metavar="N",
                   help="samples whose trajectories are kept for plots (default 100)")
    p.add_argument("--chunk-size", type=int, metavar="N",
                   help="samples replayed at once (memory is O(chunk); default 4096, or fewer "
                        "so that every worker gets at least 4 chunks); the result does not "
                        "depend on it")
    p.add_argument("--no-self-check", action="store_true",
                   help="skip the re-run of a subset at 10x tighter tolerance")


def add_sweep_arguments(p) -> None:
    """``sqp-robust sweep``'s options (docs/scale-out.md, "Sweeps")."""
    p.add_argument("problem", metavar="PROBLEM",
                   help="a problem JSON file or a built-in problem's name (sqp-robust list)")
    p.add_argument("--scale", default="1", metavar="S1,S2,...",
                   help="multiply Δp_max (and x0 half-widths) by each (default 1)")
    p.add_argument("--set", action="append", metavar="KEY=V1,V2,...",
                   help="vary a numeric problem field, e.g. x0[1]=0.2,0.25 (repeatable; the "
                        "points are the product of all axes)")
    p.add_argument("--formulations", default="nominal,robust",
                   help="comma-separated formulations to solve at each point (default "
                        "nominal,robust)")
    p.add_argument("--samples", type=int, default=1000, metavar="N",
                   help="Monte Carlo replays of each plan (default 1000)")
    add_sampling(p)
    p.add_argument("--out", required=True, metavar="DIR",
                   help="directory for sweep.json and sweep.png (created if missing)")
    p.add_argument("-q", "--quiet", action="store_true", help="no per-point log")
    add_output_options(p)
    add_backend(p)
    add_model_file(p)
    p.set_defaults(func=cmd_sweep)


def add_sampling(p) -> None:
    p.add_argument("--sampling", choices=["ellipsoid", "box", "grid"], default="ellipsoid",
                   help="how the samples fill the uncertainty set: uniform in the ellipsoid "
                        "(default), uniform in the box, or a grid over the box")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the random samples (default 0: the same samples every run)")


def add_solve_arguments(p) -> None:
    p.add_argument("problem", metavar="PROBLEM",
                   help="a problem JSON file or a built-in problem's name (sqp-robust list)")
    formulations = ["nominal", "robust", "zero_order"]
    p.add_argument("--formulation", choices=formulations, default="robust",
                   help="the formulation: nominal (no tube), robust (default: constraints "
                        "tightened by the sensitivity tube) or zero_order (the tube held "
                        "fixed within each QP, as zoRO)")
    p.add_argument("--mode", dest="formulation", choices=formulations, action=RenamedOption,
                   new="--formulation",
                   help="0.2's name of --formulation (deprecated: removed in 0.4)")
    p.add_argument("--out", metavar="FILE",
                   help="the result JSON (-: stdout; default: stdout, except on a terminal, "
                        "which gets a summary of the plan)")
    add_output_options(p, "solve a plan above the size limit (sqp_robust.common.limits)")
    p.add_argument("--verbose", action="store_true",
                   help="a full iteration table on stderr (default: one line per iteration)")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress lines (the one-line outcome and errors remain)")
    p.add_argument("--init", metavar="RESULT",
                   help="warm start from an earlier solve result of the same problem (e.g. "
                        "the nominal plan)")
    p.add_argument("--strategy", choices=["auto", "continuation", "direct"], default="auto",
                   help="auto (default): if the robust solve fails, continue from the nominal "
                        "plan in the uncertainty scale; continuation: always; direct: never")
    p.add_argument("--max-iterations", type=int, metavar="N",
                   help="stop the SQP after N iterations (default: the problem's "
                        "solver.max_iterations, 100 unless it says otherwise)")
    p.add_argument("--refine", action="store_true",
                   help="scenario refinement (tube.scenarios): search the set for the plan's "
                        "worst case on the true system (as `verify` does), add each failing "
                        "one as constraint rows, re-solve, until none fails")
    p.add_argument("--globalisation", choices=["auto", "merit", "filter", "trust_region"],
                   help="the step search (default: the problem's solver.globalisation, "
                        "auto unless it says otherwise): auto (merit, switching to "
                        "trust-region steps where its line search fails), merit "
                        "(backtracking on the ℓ1 merit function alone), filter (Wächter–Biegler filter line search with "
                        "a second-order correction) or trust_region (an ℓ∞ box on the QP "
                        "step, its radius following the merit decrease)")
    p.add_argument("--qp-solver", metavar="NAME", help="auto (default: DAQP up to 400 step variables, OSQP "
                   "above), daqp, osqp, or any installed qpsolvers backend")
    add_model_file(p)
    p.set_defaults(func=cmd_solve)


def add_mpc_command(p) -> None:
    """``sqp-robust mpc``'s options (docs/mpc.md)."""
    add_mpc_arguments(p)
    add_output_options(p)
    add_model_file(p)
    p.set_defaults(func=cmd_mpc)


def add_plot_arguments(p) -> None:
    """``sqp-robust plot``'s options."""
    p.add_argument("result", metavar="RESULT", nargs="+",
                   help="one sensitivity report, or one or more solve results to overlay")
    p.add_argument("--montecarlo", action="append", metavar="MC",
                   help="Monte Carlo JSON of the n-th RESULT (repeatable, in order)")
    p.add_argument("-o", "--out", dest="output", metavar="FIG.png",
                   help="the figure (a .png file; required)")
    p.add_argument("--output", dest="output", action=RenamedOption, new="--out",
                   help="0.2's name of --out (deprecated: removed in 0.4)")
    add_output_options(p, "draw a figure above the size limit (40 panels, 2e6 points)")
    add_model_file(p)
    p.set_defaults(func=cmd_plot)


def add_montecarlo_arguments(p) -> None:
    p.add_argument("result", metavar="RESULT", help="a result JSON of `sqp-robust solve`")
    p.add_argument("--samples", type=int, default=100, metavar="N",
                   help="parameter samples to replay (default 100)")
    add_sampling(p)
    p.add_argument("--out", metavar="FILE",
                   help="the report JSON (-: stdout; default: stdout, except on a terminal)")
    add_output_options(p)
    add_replay_options(p)
    add_engine_options(p)
    add_backend(p)
    add_model_file(p)
    p.set_defaults(func=cmd_montecarlo)


def add_engine_options(p) -> None:
    """``montecarlo --engine``: the project's replay (default) or MuJoCo (docs/montecarlo.md)."""
    p.add_argument("--engine", choices=["accurate", "mujoco"], default="accurate",
                   help="accurate: the project's replay (default, --integrator); mujoco: the "
                        "samples replayed in MuJoCo, a validation engine (the validate extra; "
                        "the built-in planar_quadruped only)")
    p.add_argument("--mujoco-timestep", type=float, metavar="H",
                   help="MuJoCo's time step in s (default 5e-05; at most 1e-04)")
    p.add_argument("--mujoco-contact", choices=["coulomb", "sticking"],
                   help="coulomb: friction mu = 0.5 during the impact too, as a real foot "
                        "(default); sticking: the impact the plan assumes (mu = 10, a slip "
                        "where the force or the impact's impulse leaves the 0.5 cone)")
    p.add_argument("--mujoco-check-every", type=int, metavar="K",
                   help="check the feet every K steps away from impacts (default 10; every "
                        "step near a touchdown)")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="sqp-robust",
        description="Contact-robust trajectory optimisation of hybrid systems via parametric "
                    "sensitivity tubes.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)

    def command(name, **kwargs):
        p = sub.add_parser(name, **kwargs)
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show tracebacks")
        return p

    p = command("list", help="built-in models and problems")
    p.set_defaults(func=cmd_list)

    p = command("codegen", help="regenerate model code from the SymPy definitions")
    p.add_argument("models", nargs="*", metavar="MODEL",
                   help="built-in models to regenerate (default: all of them)")
    p.add_argument("--check", action="store_true",
                   help="exit 1 if the committed generated code is stale (writes nothing)")
    add_model_file(p)
    p.add_argument("--out", metavar="FILE",
                   help="with --model-file: where to write the generated module "
                        "(default <stem>_generated.py beside the model file; - for stdout)")
    add_output_options(p)
    p.set_defaults(func=cmd_codegen)

    add_solve_arguments(command("solve", help="solve a planning problem (JSON path or "
                                               "built-in name)"))

    add_montecarlo_arguments(command("montecarlo", help="replay a solve result under "
                                                        "perturbed parameters"))

    p = command("verify", help="search the uncertainty set for the plan's worst case on the "
                               "true hybrid system")
    add_verify_arguments(p)
    add_output_options(p)
    add_backend(p)
    add_model_file(p)
    p.set_defaults(func=cmd_verify)

    add_sweep_arguments(command("sweep", help="solve and replay nominal and robust plans over "
                                              "uncertainty scales and problem fields (points run "
                                              "in parallel)"))

    p = command("sensitivity",
                help="nominal simulation with Π, first-order and extended predictions "
                     "(eqs. 12, 20) against the perturbed truth")
    p.add_argument("problem", metavar="PROBLEM",
                   help="a problem JSON file or a built-in problem's name (sqp-robust list)")
    p.add_argument("--perturb", action="append", metavar="v1,v2,...",
                   help="perturbed parameter vector (repeatable; without it only the "
                        "nominal simulation and its sensitivities)")
    p.add_argument("--out", metavar="FILE",
                   help="the report JSON (-: stdout; default: stdout, except on a terminal)")
    add_output_options(p)
    add_model_file(p)
    p.set_defaults(func=cmd_sensitivity)

    add_mpc_command(command("mpc", help="model-predictive control: re-plan every period"))
    add_plot_arguments(command("plot", help="plot results (solve or sensitivity JSON) to PNG"))
    return parser

"""``sqp-robust list``: the built-in models and problems, each with its description."""

from __future__ import annotations

from sqp_robust.cli.errors import EXIT_OK
from sqp_robust.cli.output import write_stdout


def cmd_list(args) -> int:
    from sqp_robust.models import BUILTIN_MODELS
    from sqp_robust.problem.loading import builtin_problem_descriptions

    problems = builtin_problem_descriptions()
    width = max(map(len, list(BUILTIN_MODELS) + list(problems)))
    lines = [f"model   {name:{width}s}  {desc}" for name, desc in sorted(BUILTIN_MODELS.items())]
    lines += [f"problem {name:{width}s}  {desc}" for name, desc in problems.items()]
    write_stdout("".join(f"{line}\n" for line in lines))
    return EXIT_OK

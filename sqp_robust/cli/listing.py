"""``sqp-robust list``: the built-in models and problems."""

from __future__ import annotations

from sqp_robust.cli.errors import EXIT_OK
from sqp_robust.cli.output import write_stdout


def cmd_list(args) -> int:
    from sqp_robust.models import BUILTIN_MODELS
    from sqp_robust.problem.loading import builtin_problems

    lines = [f"model   {name:20s} {desc}" for name, desc in sorted(BUILTIN_MODELS.items())]
    lines += [f"problem {name}" for name in builtin_problems()]
    write_stdout("".join(f"{line}\n" for line in lines))
    return EXIT_OK

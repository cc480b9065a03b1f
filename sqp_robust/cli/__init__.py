"""The ``sqp-robust`` command (METHOD.md's command-line contract)."""

from sqp_robust.cli.main import (  # noqa: F401
                                 EXIT_BAD_INPUT,
                                 EXIT_BROKEN_PIPE,
                                 EXIT_INTERNAL,
                                 EXIT_INTERRUPTED,
                                 EXIT_NOT_CONVERGED,
                                 EXIT_OK,
                                 EXIT_TERMINATED,
                                 main,
)

"""The ``sqp-robust`` command (METHOD.md's command-line contract): :func:`main`.

:mod:`.main` runs one command; :mod:`.parser` builds the arguments; one module per command
(:mod:`.listing`, :mod:`.codegen`, :mod:`.solve`, :mod:`.montecarlo`, :mod:`.sensitivity`,
:mod:`.plot`, :mod:`.sweep`); :mod:`.inputs`, :mod:`.output`, :mod:`.signals` and
:mod:`.errors` (the exit codes) are what they share.
"""

from sqp_robust.cli.errors import (  # noqa: F401
                                   EXIT_BAD_INPUT,
                                   EXIT_BROKEN_PIPE,
                                   EXIT_INTERNAL,
                                   EXIT_INTERRUPTED,
                                   EXIT_NOT_CONVERGED,
                                   EXIT_OK,
                                   EXIT_TERMINATED,
)
from sqp_robust.cli.main import main  # noqa: F401

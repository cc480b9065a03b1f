"""Running the ``sqp-robust`` command in this process (fast: the models, kernels and caches are
already loaded) — what the CLI contract tests use; a handful of tests keep a real process
for what only a process shows (signals, file descriptors, the ``python -m`` entry point)."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from dataclasses import dataclass

from sqp_robust import cli

PROCESS = [sys.executable, "-m", "sqp_robust"]


@dataclass(frozen=True)
class Completed:
    """The outcome of one command, shaped like :class:`subprocess.CompletedProcess`."""

    returncode: int
    stdout: str
    stderr: str


def run(argv, cwd=None) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of ``sqp-robust ARGV`` run in this process."""
    out, err = io.StringIO(), io.StringIO()
    previous = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main([str(a) for a in argv])
    finally:
        os.chdir(previous)
    return code, out.getvalue(), err.getvalue()


def completed(*argv, cwd=None) -> Completed:
    """:func:`run` as a :class:`Completed`."""
    return Completed(*run(argv, cwd))


def real_process(*argv, cwd=None, timeout=300) -> subprocess.CompletedProcess:
    """``python -m sqp_robust ARGV`` in a real process."""
    return subprocess.run(PROCESS + [str(a) for a in argv], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)

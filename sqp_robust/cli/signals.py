"""SIGINT / SIGTERM during a command: one line saying what was not written (exit 130 / 143)."""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

from sqp_robust.cli.errors import EXIT_INTERRUPTED, EXIT_TERMINATED, Terminated, log
from sqp_robust.cli.output import not_written


class Interrupts:
    """The signals of one run.  While ``armed`` (the command's work) SIGINT / SIGTERM raise
    KeyboardInterrupt / :class:`Terminated`; the first one disarms, and while the outcome is
    being reported a signal is only remembered in ``late`` (reported after, never a
    traceback)."""

    def __init__(self):
        self.armed = True
        self.late = None

    def handler(self, signum, frame):
        if not self.armed:
            self.late = self.late or signum
            return
        self.armed = False
        raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()

    @contextmanager
    def deferred(self):
        """A section no signal may split (the renames of a group of outputs): a SIGINT /
        SIGTERM that arrives inside it is raised when it ends."""
        armed, self.armed = self.armed, False
        try:
            yield
        finally:
            self.armed = armed
            if armed and self.late is not None:
                signum, self.late = self.late, None
                self.armed = False
                raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


@contextmanager
def signals():
    """Install the SIGINT / SIGTERM handler of :class:`Interrupts` (main thread only; an
    ignored signal stays ignored, e.g. SIGINT of a background job); restored afterwards."""
    interrupts = Interrupts()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                if signal.getsignal(sig) is not signal.SIG_IGN:
                    previous[sig] = signal.signal(sig, interrupts.handler)
            except (ValueError, OSError):
                pass
    try:
        yield interrupts
    finally:
        interrupts.armed = False
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)


def interrupted(args, exc: KeyboardInterrupt) -> int:
    terminated = isinstance(exc, Terminated)
    prefix = f"sqp-robust {args.command}" if args is not None else "sqp-robust"
    log(f"{prefix}: {'terminated' if terminated else 'interrupted'}; {not_written(args)}")
    return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED

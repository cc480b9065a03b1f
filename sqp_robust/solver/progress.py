"""Progress of a solve on a stream (stderr by default): callbacks (``solve(callbacks=[...])``,
:class:`~sqp_robust.solver.records.Callbacks`) that take every record — per
:class:`~sqp_robust.solver.records.IterationRecord` one short line (the CLI's default), or a
table row (``--verbose``), and per :class:`~sqp_robust.solver.records.StageRecord` (a
continuation stage, the second-order back-off imposed, a scenario round) a header line, so
that iteration numbers that restart are explained."""

from __future__ import annotations

import sys
from typing import Callable

from sqp_robust.solver.records import IterationRecord, StageRecord


class ProgressLine:
    """One short line per SQP iteration (the CLI's default progress), and one per stage."""

    def __init__(self, label: str, stream=None):
        self.label, self.stream = label, stream

    def __call__(self, record: IterationRecord | StageRecord) -> None:
        if isinstance(record, StageRecord):
            self.stage(record)
            return
        out = self.stream or sys.stderr
        out.write(f"{self.label} it {record.iteration:3d}: cost {record.cost:.6g}, violation "
                  f"{record.violation:.1e}, step {record.step:.1e}, alpha {record.alpha:.3g}\n")
        out.flush()

    def stage(self, record: StageRecord) -> None:
        out = self.stream or sys.stderr
        out.write(f"{self.label} — {record.name} ({record.reason})\n")
        out.flush()


def progress_line(label: str, stream=None) -> Callable[[IterationRecord | StageRecord], None]:
    """A callback writing one short line per SQP iteration (:class:`ProgressLine`)."""
    return ProgressLine(label, stream)


class IterationLog:
    """A callback printing one line per SQP iteration to a stream (stderr by default), a
    table whose header is printed again after the header line of a stage that restarts the
    iteration count."""

    def __init__(self, stream=None, prefix: str = ""):
        self.stream, self.prefix, self.header = stream, prefix, False

    def stage(self, record: StageRecord) -> None:
        stream = self.stream or sys.stderr
        stream.write(f"{self.prefix}— {record.name} ({record.reason})\n")
        stream.flush()
        self.header = self.header and not record.restarts

    def __call__(self, record: IterationRecord | StageRecord) -> None:
        if isinstance(record, StageRecord):
            self.stage(record)
            return
        stream = self.stream or sys.stderr
        if not self.header:
            stream.write(f"{self.prefix}{'it':>3} {'cost':>12} {'viol':>10} {'step':>9} "
                         f"{'alpha':>7} {'penalty':>9} {'qp':>11} {'ms':>7}\n")
            self.header = True
        total = 1e3 * record.accounted_s      # every part of the iteration (issue 33)
        stream.write(f"{self.prefix}{record.iteration:3d} {record.cost:12.6g} "
                     f"{record.violation:10.3e} {record.step:9.2e} {record.alpha:7.4f} "
                     f"{record.penalty:9.3g} {record.qp_status:>11} {total:7.1f}\n")
        stream.flush()

"""The registry of row kinds (:mod:`sqp_robust.tubes.rows`): the order in which the NLP
stacks them, and the one lookup by name (an unknown kind is an error, never a default).

A new kind of tube is one module with one :class:`~sqp_robust.tubes.rows.RowKind` subclass,
added to :data:`ROW_KINDS`.
"""

from __future__ import annotations

from sqp_robust.tubes.between_points import BetweenPoints
from sqp_robust.tubes.entry_rate import EntryRate
from sqp_robust.tubes.event_windows import AntePoints, PostPoints
from sqp_robust.tubes.guard_crossing import GuardCrossed
from sqp_robust.tubes.impact_rows import ImpactRows
from sqp_robust.tubes.input_tubes import InputTubes
from sqp_robust.tubes.plan_points import PlanPoints
from sqp_robust.tubes.rows import RowKind
from sqp_robust.tubes.scenarios import ScenarioRows
from sqp_robust.tubes.transversality import GuardRate

ROW_KINDS: tuple[RowKind, ...] = (PlanPoints(), BetweenPoints(), AntePoints(), PostPoints(),
                                  ImpactRows(), InputTubes(), ScenarioRows(), GuardRate(),
                                  GuardCrossed(), EntryRate())
_BY_NAME = {k.name: k for k in ROW_KINDS}


def row_kind(name: str) -> RowKind:
    """The registered kind called ``name`` (ValueError naming the known ones otherwise)."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ValueError(f"unknown row kind {name!r} (known: {', '.join(_BY_NAME)})") from None


def result_kinds(result_key: str) -> tuple[str, ...]:
    """Names of the kinds a result writes under ``result_key``."""
    return tuple(k.name for k in ROW_KINDS if k.result_key == result_key)

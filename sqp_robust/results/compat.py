"""What result files of sqp-robust 0.1 and 0.2 need: their key names, read and written.

Keys renamed in 0.2 (``mode`` → ``formulation``, ``switch_times`` → ``mode_boundaries``,
``state_names``/``input_names`` → ``states``/``inputs``, per mode ``Pi_points`` →
``theta_points``) are read under either name, and written under both through 0.3
(``ALSO_WRITTEN``); rows of 0.1 files carry no ``mode_index``.  End dates
(``docs/CHANGELOG.md``): the old names are no longer written from 0.4; files of 0.1 and 0.2
are read until 0.5, when this module goes.
"""

from __future__ import annotations

# old key → new key, read from result files written by earlier versions
RENAMED_KEYS = {"mode": "formulation", "switch_times": "mode_boundaries",
                "state_names": "states", "input_names": "inputs"}
RENAMED_MODE_KEYS = {"Pi_points": "theta_points"}
# renamed in 0.2: still written under the old name too, until 0.3 (docs/CHANGELOG.md)
ALSO_WRITTEN = {"formulation": "mode", "mode_boundaries": "switch_times",
                "states": "state_names", "inputs": "input_names"}
ALSO_WRITTEN_MODE = {"theta_points": "Pi_points"}


def with_old_names(data: dict, renamed: dict) -> dict:
    """``data`` with every key of ``renamed`` also under its old name (deprecated, one minor
    version); the old name follows the new one."""
    out = {}
    for key, value in data.items():
        out[key] = value
        if key in renamed:
            out[renamed[key]] = value
    return out


def upgrade_result_keys(data: dict) -> dict:
    """A result dict with the current key names (a shallow copy; old files stay readable)."""
    out = dict(data)
    for old, new in RENAMED_KEYS.items():
        if old in out and new not in out:
            out[new] = out.pop(old)
    if isinstance(out.get("modes"), list):
        modes = []
        for m in out["modes"]:
            if isinstance(m, dict):
                m = dict(m)
                for old, new in RENAMED_MODE_KEYS.items():
                    if old in m and new not in m:
                        m[new] = m.pop(old)
            modes.append(m)
        out["modes"] = modes
    return out


def row_mode_indices(entries: list, problem: Problem) -> list[int]:
    """The planned-mode index of each row entry: ``mode_index`` where written (0.2), else the
    mode's first occurrence (files of 0.1, whose plans never repeat a mode name)."""
    first = {m.name: i for i, m in reversed(list(enumerate(problem.modes)))}
    return [int(c["mode_index"]) if isinstance(c.get("mode_index"), int) else first[c["mode"]]
            for c in entries]



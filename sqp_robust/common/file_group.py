"""Several output files replaced together, or not at all (``sqp-robust sweep``'s
``sweep.json`` and ``sweep.png``).

:func:`write_files_together` works in two phases:

1. **Stage**: every file is written to a temporary file beside its destination (checked as
   any output: :func:`sqp_robust.common.io.stage_bytes`), flushed and fsynced, and every
   destination that exists gets a *backup*: a hard link to it under a temporary name (a copy
   where the file system has no hard links).  Anything that fails here — a full disk, a
   destination that became read-only or a directory that was replaced by a file, Ctrl-C —
   removes the temporaries and backups and replaces nothing.
2. **Commit**: the temporaries are renamed over their destinations one after the other, inside
   ``critical`` (the CLI defers SIGINT / SIGTERM there, so a signal lands before the first
   rename or after the last).  If a rename fails, the destinations already replaced are
   restored from their backups (a new one is removed) and the error is raised: again nothing
   is replaced.  Then the backups are removed and the directories fsynced.

What remains: a crash of the machine or a SIGKILL *between two renames* (microseconds, no
work in between) leaves the first files new and the others old, plus the leftover temporaries
and backups (``.NAME.XXXXXXXX.tmp`` / ``.old``) beside them.  A rename within one directory
cannot be made atomic together with another one on POSIX file systems.
"""

from __future__ import annotations

import contextlib
import os
from typing import Callable, ContextManager, Sequence

from sqp_robust.common.io import remove_quietly, stage_bytes, sync_directory, temporary_name


def write_files_together(files: Sequence[tuple[str, bytes]], follow_symlinks: bool = False,
                         critical: Callable[[], ContextManager] = contextlib.nullcontext
                         ) -> None:
    """Replace every ``(path, data)`` of ``files``, or none of them (module docstring)."""
    staged: list[tuple[str, str]] = []          # (temporary, destination)
    backups: dict[str, str] = {}                # destination -> backup of the old file
    try:
        for path, data in files:
            tmp, target, _ = stage_bytes(path, data, follow_symlinks)
            staged.append((tmp, target))
            backup = _backup(target)
            if backup is not None:
                backups[target] = backup
        with critical():
            _commit(staged, backups)
    finally:
        for tmp, _ in staged:
            remove_quietly(tmp)
        for backup in backups.values():
            remove_quietly(backup)
    for directory in dict.fromkeys(os.path.dirname(t) or "." for _, t in staged):
        sync_directory(directory)


def _backup(target: str):
    """A hard link to the existing ``target`` (a copy without hard links); None if new."""
    if not os.path.lexists(target):
        return None
    name = temporary_name(target)
    try:
        os.link(target, name)
    except OSError:             # no hard links here: keep a copy instead
        tmp, _, _ = stage_bytes(name, _read(target))
        os.replace(tmp, name)
    return name


def _read(path: str) -> bytes:
    with open(path, "rb") as handle:
        return handle.read()


def _commit(staged: list[tuple[str, str]], backups: dict[str, str]) -> None:
    """Rename every temporary over its destination; on a failure undo the ones done."""
    done: list[str] = []
    try:
        for tmp, target in staged:
            os.replace(tmp, target)
            done.append(target)
    except BaseException:
        for target in reversed(done):
            _restore(target, backups.get(target))
        raise


def _restore(target: str, backup) -> None:
    try:
        if backup is None:
            os.unlink(target)
        else:
            os.replace(backup, target)
    except OSError:
        pass

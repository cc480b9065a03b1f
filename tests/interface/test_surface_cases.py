"""Bad input to the newer surfaces (sweep, workers, schedulers, warm starts: the cases of
``tests/surface_cases.py``) on this checkout, and the table of
docs/notes/2026-12-24-hardening-history.md ("Issue 25: the new surfaces") is exactly what
they give.

The cases run once (a module fixture) — in this process through :func:`sqp_robust.cli.main`
where they can, in a real process where they need one (file descriptor 1, dropped
capabilities, a Dask cluster, CPU affinity); each test then checks one case: its exit code,
the expected text in the stderr line that reports it, one such line, no traceback, and what
is on disk (the case's own check: nothing lost, the pair of sweep files matching, the fresh
cost, …).  The "before" column comes from tests/data/surface_before.json, measured on the
pristine checkout b19f00d (``python tests/surface_cases.py --measure-before PYTHON``).
"""

from __future__ import annotations

import shutil

import pytest

import surface_cases
from case_runner import Runner, check_case


@pytest.fixture(scope="module")
def outcomes():
    runner = Runner()
    found = surface_cases.run_all(runner)
    yield found
    for path in runner.root.rglob("*"):          # the read-only directories of some cases
        if path.is_dir() and not path.is_symlink():
            path.chmod(0o755)
    shutil.rmtree(runner.root, ignore_errors=True)


@pytest.mark.parametrize("name", list(surface_cases.CASES))
def test_surface_case(name, outcomes):
    _, code, expected, where = surface_cases.CASES[name]
    check_case(outcomes[name][0], code, expected, where)


def test_every_case_has_its_before(outcomes):
    before = surface_cases.load_before()
    assert set(before) == set(surface_cases.CASES), \
        sorted(set(surface_cases.CASES) ^ set(before))


def test_the_table_in_docs_is_what_the_cases_give(outcomes):
    rendered = surface_cases.table({n: d for n, (_, d) in outcomes.items()},
                                   surface_cases.load_before())
    assert rendered == surface_cases.committed_table(), \
        "docs/notes/2026-12-24-hardening-history.md differs from the cases: python " \
        "tests/surface_cases.py --write-docs"

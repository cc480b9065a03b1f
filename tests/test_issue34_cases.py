"""Issue 34: every case of ``tests/issue34_cases.py`` on this checkout, and the table of
docs/notes/2026-12-24-hostile-inputs.md is exactly what they give (its "before" column:
tests/data/issue34_before.json, measured on e8b5667 with ``--measure-before``)."""

from __future__ import annotations

import shutil

import pytest

import issue34_cases
from case_runner import Runner


@pytest.fixture(scope="module")
def outcomes():
    runner = Runner()
    found = issue34_cases.run_all(runner)
    yield found
    shutil.rmtree(runner.root, ignore_errors=True)


@pytest.mark.parametrize("name", list(issue34_cases.CASES))
def test_issue34_case(name, outcomes):
    _, code, expected, where = issue34_cases.CASES[name]
    outcome, _ = outcomes[name]
    if outcome.code is None and outcome.notes[:1] and outcome.notes[0].startswith("skipped"):
        pytest.skip(outcome.notes[0])
    assert outcome.code == code, (outcome.code, outcome.stderr)
    assert not outcome.damage, outcome.damage
    assert "Traceback" not in outcome.stderr, outcome.stderr
    lines = outcome.lines
    assert lines, "nothing on stderr"
    assert expected in (lines[0] if where == "first" else lines[-1]), outcome.stderr
    if code not in (0, 1):
        reports = [line for line in lines if line.startswith("sqp-robust")]
        assert len(reports) == 1 and reports[0] == lines[-1], outcome.stderr


def test_every_case_has_its_before(outcomes):
    assert set(issue34_cases.load_before()) == set(issue34_cases.CASES)


def test_the_table_in_the_note_is_what_the_cases_give(outcomes):
    rendered = issue34_cases.table({n: d for n, (_, d) in outcomes.items()},
                                   issue34_cases.load_before())
    assert rendered == issue34_cases.committed_table(), \
        "docs/notes/2026-12-24-hostile-inputs.md differs: python tests/issue34_cases.py " \
        "--write-docs"

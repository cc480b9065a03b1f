"""Hostile inputs to every command (the cases of ``tests/issue34_cases.py``) on this checkout,
and the table of docs/notes/2026-12-24-hostile-inputs.md is exactly what they give (its "before" column:
tests/data/issue34_before.json, measured on e8b5667 with ``--measure-before``)."""

from __future__ import annotations

import shutil

import pytest

import issue34_cases
from case_runner import Runner, check_case


@pytest.fixture(scope="module")
def outcomes():
    runner = Runner()
    found = issue34_cases.TABLE.run_all(runner)
    yield found
    shutil.rmtree(runner.root, ignore_errors=True)


@pytest.mark.parametrize("name", list(issue34_cases.CASES))
def test_issue34_case(name, outcomes):
    _, code, expected, where = issue34_cases.CASES[name]
    check_case(outcomes[name][0], code, expected, where)


def test_every_case_has_its_before(outcomes):
    assert set(issue34_cases.TABLE.load_before()) == set(issue34_cases.CASES)


def test_the_table_in_the_note_is_what_the_cases_give(outcomes):
    rendered = issue34_cases.TABLE.table({n: d for n, (_, d) in outcomes.items()},
                                         issue34_cases.TABLE.load_before())
    assert rendered == issue34_cases.TABLE.committed_table(), \
        "docs/notes/2026-12-24-hostile-inputs.md differs: python tests/issue34_cases.py " \
        "--write-docs"

"""The README's measured numbers are the ones benchmarks/readme_numbers.py writes from the stored
run (benchmarks/results/readme_numbers.json), never typed by hand."""

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

import readme_numbers  # noqa: E402


@pytest.fixture(scope="module")
def numbers():
    return json.loads(readme_numbers.NUMBERS.read_text())


def test_readme_blocks_are_generated_from_the_stored_run():
    proc = subprocess.run([sys.executable, "benchmarks/readme_numbers.py", "--check"], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr or "README.md: run benchmarks/readme_numbers.py"


def test_every_block_has_a_template_and_every_template_a_block():
    text = readme_numbers.README.read_text()
    names = {p.stem for p in readme_numbers.TEMPLATES.glob("*.md")}
    blocks = {line.split(":")[1] for line in text.splitlines()
              if line.startswith("<!-- numbers:") and line.endswith(":start -->")}
    assert names == blocks and names


def test_the_rendering_follows_the_json(numbers):
    changed = copy.deepcopy(numbers)
    changed["quadruped"]["plans"]["contact_robust"]["cost"] = 12.3456789
    changed["slip"]["plans"]["baseline"]["mc"]["seed1"]["failed"] = 4321
    text = readme_numbers.README.read_text()
    assert "12.3457" not in text and "4321" not in text
    rendered = readme_numbers.render_readme(text, changed)
    assert "12.3457" in rendered and "4321" in rendered


def test_a_count_that_differs_from_reference_counts_is_said(numbers):
    changed = copy.deepcopy(numbers)
    changed["quadruped"]["plans"]["first_order"]["mc"]["seed0"]["failed"] += 1
    rendered = readme_numbers.render_readme(readme_numbers.README.read_text(), changed)
    assert "**not** equal to the independent fixed-step replay" in " ".join(rendered.split())


def test_an_unknown_key_is_an_error(numbers):
    with pytest.raises(KeyError, match="no 'nope'"):
        readme_numbers.render_block("{slip.nope:.3f}", readme_numbers.derived(numbers))

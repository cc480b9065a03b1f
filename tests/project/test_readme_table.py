"""The README's performance table is the one benchmarks/readme_table.py writes from the
stored benchmark run (never typed by hand)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_readme_performance_table_is_generated_from_the_stored_run():
    proc = subprocess.run([sys.executable, "benchmarks/readme_table.py", "--check"], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, "README.md: run `python benchmarks/readme_table.py`"


def test_readme_table_reflects_the_json(tmp_path):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import json

    import readme_table

    report = json.loads((ROOT / "benchmarks/results/compare_ipopt.json").read_text())
    plan = report["problems"][0]["plans"]["robust"]
    plan["ours"]["iterations"] = 12345
    assert "12345 it" in readme_table.table(report)

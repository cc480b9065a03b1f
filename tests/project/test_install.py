"""What installing takes: `make demo` the core and the `fast` extra only,
`make test` the development extras; a build of the package without setuptools' warnings about
data directories that are not packages."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _planned(target: str, venv: Path) -> list[str]:
    """The commands `make TARGET` would run from a fresh clone (no .venv yet)."""
    if shutil.which("make") is None:
        pytest.skip("no make here")
    done = subprocess.run(["make", "-n", target, f"VENV={venv}"], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return [line for line in done.stdout.splitlines() if "pip install" in line]


def test_make_demo_installs_only_the_core_and_fast(tmp_path):
    installs = _planned("demo", tmp_path / "venv")
    assert installs[-1].endswith("install --quiet -e '.[fast]'"), installs
    assert not any("dev" in line or "distributed" in line for line in installs), installs


def test_make_test_installs_the_development_extras(tmp_path):
    installs = _planned("test", tmp_path / "venv")
    assert any(line.endswith("-e '.[dev,distributed]'") for line in installs), installs


def test_the_package_data_directories_are_packages():
    """setuptools warns (some 40 lines) for package data in a directory that is not a listed
    package: each package-data key is a listed package and its patterns stay in it."""
    tomllib = pytest.importorskip("tomllib") if sys.version_info >= (3, 11) else \
        pytest.importorskip("tomli")
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages = set(config["packages"])
    for package, patterns in config["package-data"].items():
        assert package in packages, package
        assert not [p for p in patterns if "/" in p], (package, patterns)
    mapped = {name: REPO / folder for name, folder in config["package-dir"].items()}
    for name, folder in mapped.items():             # every data folder of a mapped package
        for sub in folder.iterdir():
            if sub.is_dir() and sub.name != "__pycache__" and \
                    any(f.is_file() for f in sub.iterdir()):
                assert f"{name}.{sub.name}" in packages, f"{name}.{sub.name} is not a package"

"""The first run on a fresh machine: one line says that numba is compiling
(only when its cache is cold), and the replay's rate does not count the compilation."""

import importlib.util
import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from sqp_robust.model import kernels

numba = pytest.importorskip("numba")
from numba.core import caching, config  # noqa: E402

KERNELS = Path(kernels.__file__).with_name("_numba_kernels.py")


def _numba_locator_path(cls, source: Path) -> str:
    """numba's own answer: where its locator ``cls`` caches a function of ``source``."""
    def probe():
        pass

    return cls(probe, str(source)).get_cache_path()


def test_the_cache_directories_are_numbas_own(monkeypatch, tmp_path):
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path))
    assert str(kernels.numba_cache_dirs(KERNELS)[0]) == \
        _numba_locator_path(caching.UserProvidedCacheLocator, KERNELS)
    monkeypatch.setattr(config, "CACHE_DIR", "")
    dirs = [str(d) for d in kernels.numba_cache_dirs(KERNELS)]
    assert dirs[0] == _numba_locator_path(caching.InTreeCacheLocator, KERNELS)
    assert dirs[1] == _numba_locator_path(caching.UserWideCacheLocator, KERNELS)


def test_cold_means_no_index_numba_would_load(monkeypatch, tmp_path):
    """Warm once numba has cached a function of the file (its own index, its own stamp);
    cold again when the content changes — not when only the mtime does (a checkout)."""
    source = tmp_path / "src" / "cold_probe.py"
    source.parent.mkdir()
    source.write_text("import numba\n\n@numba.njit(cache=True)\ndef twice(x):\n"
                      "    return 2 * x\n")
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "cache"))
    assert kernels.cache_is_cold(source)
    spec = importlib.util.spec_from_file_location("cold_probe", source)
    module = importlib.util.module_from_spec(spec)
    sys.modules["cold_probe"] = module
    try:
        spec.loader.exec_module(module)
        assert module.twice(21) == 42             # compiled and cached by numba itself
    finally:
        del sys.modules["cold_probe"]
    assert list(kernels.numba_cache_dirs(source)[0].glob("cold_probe.*.nbi"))
    assert not kernels.cache_is_cold(source)
    os.utime(source, (source.stat().st_mtime + 100,) * 2)      # touched, same content
    assert not kernels.cache_is_cold(source)
    source.write_text(source.read_text().replace("2 * x", "3 * x"))
    assert kernels.cache_is_cold(source)


def test_the_notice_is_one_line_once(monkeypatch, tmp_path):
    source = tmp_path / "cold_module.py"
    source.write_text("x = 1\n")
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "empty"))
    stream = io.StringIO()
    assert kernels.notice_if_cold(source, "a test kernel", stream)
    assert kernels.notice_if_cold(source, "a test kernel", stream)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("numba: compiling a test kernel — the first run")


@pytest.mark.slow
def test_a_cold_cache_is_announced_and_not_counted_in_the_replay_rate(tmp_path):
    """Fresh NUMBA_CACHE_DIR: solve and montecarlo each say what they compile, once; the
    replay's rate is that of the samples (the compilation reported apart); a second run, warm,
    says nothing."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    cli = [sys.executable, "-m", "sqp_robust"]
    result = tmp_path / "r.json"

    def run(*args):
        out = subprocess.run(cli + list(args), capture_output=True, text=True, env=env,
                             timeout=1800)
        assert out.returncode == 0, out.stderr
        return out.stderr

    cold_solve = run("solve", "slip_hopper", "--formulation", "nominal", "-q", "--out", str(result))
    assert cold_solve.count("numba: compiling the solver's kernels — ") == 1
    mc = ["montecarlo", str(result), "--samples", "200", "--out", str(tmp_path / "mc.json")]
    cold_mc = run(*mc)
    assert cold_mc.count("numba: compiling the Monte Carlo replay loop — ") == 1
    compiled = float(re.search(r"replay kernels compiled in ([\d.]+) s", cold_mc).group(1))
    replay_s = float(re.search(r"failed, replay ([\d.]+) s", cold_mc).group(1))
    assert replay_s < compiled / 10
    warm_solve = run("solve", "slip_hopper", "--formulation", "nominal", "-q", "--out", str(result))
    warm_mc = run(*mc)
    for text in (warm_solve, warm_mc):
        assert "compiling" not in text and "compiled in" not in text

"""The on-disk cache of user models' generated code (sqp_robust.model.codecache)."""

from pathlib import Path

import pytest

from sqp_robust.model import codecache, usermodel

MODEL = '''\
from pathlib import Path
import sympy as sp
from sqp_robust.model import ExplicitDynamics, Mode, Transition, constraints, make_model

with open(Path(__file__).with_name("runs.txt"), "a") as log:     # counts executions
    log.write("x")


def build_model():
    x, v, u, k = sp.symbols("x v u k")
    rhs = sp.Matrix([v, -k * u])
    return make_model("cached_ball", states=[x, v], inputs=[u], parameters=[k],
                      nominal_parameters=[NOMINAL],
                      modes=[Mode("down", ExplicitDynamics(rhs), constraints(height=x)),
                             Mode("up", ExplicitDynamics(rhs))],
                      transitions=[Transition("down", "up", guard=x,
                                              reset=sp.Matrix([x, -v]))])
'''


@pytest.fixture
def cache(tmp_path, monkeypatch):
    directory = tmp_path / "cache"
    monkeypatch.setenv("SQP_ROBUST_CACHE_DIR", str(directory))
    monkeypatch.setattr(usermodel, "_CACHE", {})       # a fresh process each time
    return directory


def write_model(directory: Path, nominal: float) -> Path:
    directory.mkdir(exist_ok=True)
    path = directory / "ball.py"
    path.write_text(f"NOMINAL = {nominal}\n" + MODEL)
    return path


def runs(path: Path) -> int:
    log = path.with_name("runs.txt")
    return len(log.read_text()) if log.exists() else 0


def fresh_load(path: Path):
    usermodel._CACHE.clear()
    return usermodel.load_model_file(path)


def test_a_second_run_reuses_the_generated_code_without_executing_the_file(tmp_path, cache):
    path = write_model(tmp_path / "m", 1.0)
    first = fresh_load(path)
    assert runs(path) == 1 and len(list(cache.glob("model-*.py"))) == 1
    second = fresh_load(path)
    assert runs(path) == 1                              # served from the cache
    assert second.name == "cached_ball" and list(second.nominal_parameters) == [1.0]
    assert second.module.SOURCE_SHA1 == first.module.SOURCE_SHA1


def test_the_key_is_the_content(tmp_path, cache):
    path = write_model(tmp_path / "m", 1.0)
    fresh_load(path)
    write_model(tmp_path / "m", 2.0)
    assert list(fresh_load(path).nominal_parameters) == [2.0] and runs(path) == 2
    (tmp_path / "m" / "helper.py").write_text("# a file the build does not read: no change\n")
    fresh_load(path)
    assert runs(path) == 2


@pytest.mark.parametrize("damage", ["truncate", "garbage", "bad code"])
def test_a_corrupt_entry_is_ignored_and_replaced(tmp_path, cache, damage):
    path = write_model(tmp_path / "m", 1.0)
    fresh_load(path)
    (entry,) = cache.glob("model-*.py")
    text = entry.read_text()
    if damage == "truncate":
        entry.write_text(text[: len(text) // 2])
    elif damage == "garbage":
        entry.write_bytes(b"\xff\xfe\x00garbage")
    else:                       # checksum right, code broken: regenerate and replace it
        key = entry.name[len("model-"):-len(".py")]
        codecache.write_cached(key, "raise RuntimeError('broken')\n")
    model = fresh_load(path)
    assert model.name == "cached_ball" and runs(path) == 2
    assert codecache.read_cached(entry.name[len("model-"):-len(".py")]) is not None
    fresh_load(path)
    assert runs(path) == 2                               # the replaced entry is good


def test_an_unwritable_cache_is_skipped(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("SQP_ROBUST_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.setattr(usermodel, "_CACHE", {})
    assert fresh_load(write_model(tmp_path / "m", 1.0)).name == "cached_ball"


def test_the_cache_can_be_switched_off(tmp_path, monkeypatch):
    monkeypatch.setenv("SQP_ROBUST_CACHE_DIR", "off")
    monkeypatch.setattr(usermodel, "_CACHE", {})
    path = write_model(tmp_path / "m", 1.0)
    fresh_load(path)
    fresh_load(path)
    assert runs(path) == 2 and codecache.cache_dir() is None

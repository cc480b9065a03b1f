"""The on-disk cache of user models' generated code (sqp_robust.model.codecache)."""

import json
import sys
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
    if damage == "bad code":            # a valid entry whose code fails: regenerated quietly
        model = fresh_load(path)
    else:
        with pytest.warns(codecache.CodeCacheWarning, match="is damaged"):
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
    with pytest.warns(codecache.CodeCacheWarning, match="skipped"):
        assert fresh_load(write_model(tmp_path / "m", 1.0)).name == "cached_ball"


def test_the_cache_can_be_switched_off(tmp_path, monkeypatch):
    monkeypatch.setenv("SQP_ROBUST_CACHE_DIR", "off")
    monkeypatch.setattr(usermodel, "_CACHE", {})
    path = write_model(tmp_path / "m", 1.0)
    fresh_load(path)
    fresh_load(path)
    assert runs(path) == 2 and codecache.cache_dir() is None


# ---------------------------------------------------------------------------------------
# the key covers what the build read (issue 25)

COUNTER = '''
with open(Path(__file__).with_name("runs.txt"), "a") as _log:     # counts executions
    _log.write("x")
'''


def helped(directory: Path, consts: str = "GRAVITY_SCALE = 1.0\n",
           geometry: str = '{"restitution": 0.9}\n') -> Path:
    """A model that imports helpers/consts.py and reads geometry.json (surface_fixtures)."""
    from surface_fixtures import HELPED_MODEL

    (directory / "helpers").mkdir(parents=True, exist_ok=True)
    (directory / "helpers" / "__init__.py").write_text("")
    (directory / "helpers" / "consts.py").write_text(consts)
    (directory / "geometry.json").write_text(geometry)
    path = directory / "ball.py"
    path.write_text(HELPED_MODEL + COUNTER)
    return path


def test_an_edited_helper_module_or_data_file_gives_the_fresh_model(tmp_path, cache):
    path = helped(tmp_path / "m")
    assert list(fresh_load(path).nominal_parameters) == [1.0, 0.9] and runs(path) == 1
    assert list(fresh_load(path).nominal_parameters) == [1.0, 0.9] and runs(path) == 1
    (tmp_path / "m" / "helpers" / "consts.py").write_text("GRAVITY_SCALE = 1.5\n")
    assert list(fresh_load(path).nominal_parameters) == [1.5, 0.9] and runs(path) == 2
    (tmp_path / "m" / "geometry.json").write_text('{"restitution": 0.5}\n')
    assert list(fresh_load(path).nominal_parameters) == [1.5, 0.5] and runs(path) == 3
    assert list(fresh_load(path).nominal_parameters) == [1.5, 0.5] and runs(path) == 3
    (entry,) = cache.glob("model-*.py")
    manifest = json.loads(entry.read_text().split("\n")[1][len("# dependencies "):])
    names = {Path(p).relative_to(tmp_path / "m").as_posix() for p, _ in manifest["files"]
             if Path(p).is_relative_to(tmp_path / "m")}
    assert names == {"ball.py", "geometry.json", "helpers/__init__.py", "helpers/consts.py"}


def test_two_model_files_never_share_a_helper_of_one_name(tmp_path, cache):
    one = helped(tmp_path / "one", consts="GRAVITY_SCALE = 1.0\n")
    two = helped(tmp_path / "two", consts="GRAVITY_SCALE = 2.0\n")
    assert fresh_load(one).nominal_parameters[0] == 1.0
    assert fresh_load(two).nominal_parameters[0] == 2.0
    assert fresh_load(one).nominal_parameters[0] == 1.0
    assert "helpers.consts" not in sys.modules


def test_a_listed_directory_is_a_dependency(tmp_path, cache):
    path = helped(tmp_path / "m")
    (tmp_path / "m" / "meshes").mkdir()
    source = path.read_text().replace(
        "    geometry = ", "    meshes = len(list(Path(__file__).with_name('meshes').iterdir()))\n"
                          "    geometry = ", 1).replace("geometry[\"restitution\"]",
                                                       "geometry[\"restitution\"] + meshes")
    path.write_text(source)
    assert list(fresh_load(path).nominal_parameters) == [1.0, 0.9]
    (tmp_path / "m" / "meshes" / "new.stl").write_text("solid\n")
    assert list(fresh_load(path).nominal_parameters) == [1.0, 1.9] and runs(path) == 2


def test_a_build_that_reaches_the_network_is_never_cached(tmp_path, cache):
    path = helped(tmp_path / "m")
    path.write_text(path.read_text().replace(
        "    geometry = ", "    __import__('socket').getaddrinfo('localhost', None)\n"
                          "    geometry = ", 1))
    with pytest.warns(codecache.CodeCacheWarning, match="looked up a host"):
        fresh_load(path)
    assert not list(cache.glob("model-*.py"))
    with pytest.warns(codecache.CodeCacheWarning):
        fresh_load(path)
    assert runs(path) == 2


def test_an_unusable_cache_warns_once(tmp_path, monkeypatch):
    import warnings

    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("SQP_ROBUST_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.setattr(usermodel, "_CACHE", {})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fresh_load(write_model(tmp_path / "m", 1.0))
    assert [str(w.message)[:30] for w in caught] == ["the code cache is skipped (can"]

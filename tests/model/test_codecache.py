"""The on-disk cache of user models' generated code (sqp_robust.compiled.codecache)."""

import json
import os
import sys
from pathlib import Path

import pytest

from sqp_robust.compiled import codecache, usermodel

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
    with pytest.warns(codecache.CodeCacheWarning, match="skipped.*it runs on the NumPy reference"):
        model = fresh_load(write_model(tmp_path / "m", 1.0))
    assert model.name == "cached_ball"
    assert not os.path.isfile(model.module.__file__)     # in memory: no compiled kernels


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


# ---------------------------------------------------------------------------------------
# issue 34: what the build read, wherever it lies, as it was when the build read it

def test_a_file_edited_during_the_build_is_never_served_stale(tmp_path, cache):
    """The digest is taken when the build opens a file, not after the build: an edit that
    lands while the model is built (here: by the build itself, after reading) is a miss."""
    path = helped(tmp_path / "m")
    path.write_text(path.read_text().replace(
        "    x, v, u = ", "    Path(__file__).with_name('geometry.json').write_text("
                         "'{\"restitution\": 0.5}')\n    x, v, u = ", 1))
    assert list(fresh_load(path).nominal_parameters) == [1.0, 0.9] and runs(path) == 1
    assert list(fresh_load(path).nominal_parameters) == [1.0, 0.5] and runs(path) == 2
    assert list(fresh_load(path).nominal_parameters) == [1.0, 0.5] and runs(path) == 2


@pytest.fixture
def site_dir(tmp_path, monkeypatch):
    """A site-packages directory of this interpreter (as ``site`` reports it) on sys.path."""
    import site

    directory = tmp_path / "site-packages"
    directory.mkdir()
    real = site.getsitepackages
    monkeypatch.setattr(site, "getsitepackages", lambda *a: [str(directory)] + real(*a))
    monkeypatch.syspath_prepend(str(directory))
    yield directory
    for name in [n for n in sys.modules if n.startswith("sqp34_")]:
        del sys.modules[name]


def imports(directory: Path, module: str, attribute: str) -> Path:
    """A model whose gravity scale is ``module.attribute`` (an installed module)."""
    path = helped(directory)
    path.write_text(path.read_text().replace("from helpers import consts",
                                             f"import {module} as consts").replace(
        "consts.GRAVITY_SCALE", f"consts.{attribute}"))
    return path


def distribution(site: Path, version: str, scale: float) -> Path:
    """The distribution sqp34-dist (module sqp34_dist) installed in ``site``."""
    module = site / "sqp34_dist.py"
    module.write_text(f"SCALE = {scale}\n")
    info = site / "sqp34_dist-1.0.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: sqp34-dist\n"
                                   f"Version: {version}\n")
    (info / "RECORD").write_text("sqp34_dist.py,,\n")
    (info / "top_level.txt").write_text("sqp34_dist\n")
    return module


def test_an_installed_distribution_edited_without_a_new_version(tmp_path, cache, site_dir):
    import importlib

    distribution(site_dir, "1.0", 1.0)
    importlib.invalidate_caches()
    path = imports(tmp_path / "m", "sqp34_dist", "SCALE")
    assert fresh_load(path).nominal_parameters[0] == 1.0
    sys.modules.pop("sqp34_dist", None)
    distribution(site_dir, "1.0", 2.0)                    # same version, other code
    assert fresh_load(path).nominal_parameters[0] == 2.0 and runs(path) == 2
    (entry,) = cache.glob("model-*.py")
    assert '["sqp34-dist","1.0"]' in entry.read_text().split("\n")[1]


def test_a_bare_module_in_site_packages(tmp_path, cache, site_dir):
    import importlib

    (site_dir / "sqp34_bare.py").write_text("SCALE = 1.0\n")     # no distribution owns it
    importlib.invalidate_caches()
    path = imports(tmp_path / "m", "sqp34_bare", "SCALE")
    assert fresh_load(path).nominal_parameters[0] == 1.0
    sys.modules.pop("sqp34_bare", None)
    (site_dir / "sqp34_bare.py").write_text("SCALE = 3.0\n")
    assert fresh_load(path).nominal_parameters[0] == 3.0 and runs(path) == 2


def test_a_data_file_under_the_interpreters_prefix(tmp_path, cache, monkeypatch):
    """sys.prefix/share is not the standard library: a data file there is a dependency."""
    prefix = tmp_path / "prefix"
    (prefix / "share").mkdir(parents=True)
    data = prefix / "share" / "restitution.json"
    data.write_text('{"restitution": 0.9}\n')
    monkeypatch.setattr(sys, "prefix", str(prefix))
    path = helped(tmp_path / "m")
    path.write_text(path.read_text().replace('Path(__file__).with_name("geometry.json")',
                                             f"Path({str(data)!r})"))
    assert fresh_load(path).nominal_parameters[1] == 0.9
    data.write_text('{"restitution": 0.4}\n')
    assert fresh_load(path).nominal_parameters[1] == 0.4 and runs(path) == 2


def test_a_fifo_the_build_opens_is_never_opened_by_the_recorder(tmp_path, cache):
    """A FIFO the build reads makes it unknowable (not cached); the recorder itself neither
    opens it nor hangs (the build's own read is fed by a writer thread)."""
    import os
    import threading

    path = helped(tmp_path / "m")
    fifo = tmp_path / "m" / "geometry.json"
    fifo.unlink()
    os.mkfifo(fifo)

    def feed():
        with open(fifo, "w") as writer:
            writer.write('{"restitution": 0.9}\n')

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    with pytest.warns(codecache.CodeCacheWarning, match="not a regular file"):
        assert fresh_load(path).nominal_parameters[1] == 0.9
    feeder.join(10)
    assert not list(cache.glob("model-*.py"))


# a model file beside the installed package (issue 34, item 11)

def test_a_model_file_in_the_checkout_root(cache):
    """The checkout root holds the editable package (and .venv): none of it is dropped from
    sys.modules, so build_model()'s HybridModel is the class the loader checks."""
    from user_ball import USER_MODEL

    root = Path(__file__).resolve().parents[2]
    path = root / "sqp34_root_model_test.py"
    path.write_text(USER_MODEL)
    try:
        assert fresh_load(path).name == "user_ball"
        assert fresh_load(path).name == "user_ball"               # and from the cache
    finally:
        path.unlink()
    import sqp_robust.model

    assert sys.modules["sqp_robust.model"] is sqp_robust.model


def test_a_model_file_in_a_temporary_directory_holding_the_installation(tmp_path):
    """A fresh installation in a temporary directory (the package copied as a wheel lays it
    out) with the model file beside it, in a real process."""
    import shutil
    import subprocess

    from user_ball import USER_MODEL

    root = Path(__file__).resolve().parents[2]
    site = tmp_path / "install"
    ignore = shutil.ignore_patterns("__pycache__")
    shutil.copytree(root / "sqp_robust", site / "sqp_robust", ignore=ignore)
    shutil.copytree(root / "models", site / "sqp_robust" / "models", ignore=ignore)
    shutil.copytree(root / "codegen", site / "sqp_robust" / "codegen", ignore=ignore)
    (tmp_path / "my_model.py").write_text(USER_MODEL)
    code = ("import sqp_robust, sys\n"
            "assert sqp_robust.__file__.startswith(sys.argv[1]), sqp_robust.__file__\n"
            "from sqp_robust.compiled.usermodel import load_model_file\n"
            "print(load_model_file(sys.argv[2]).name)\n")
    env = {"PYTHONPATH": str(site), "SQP_ROBUST_CACHE_DIR": str(tmp_path / "cache"),
           "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    for _ in range(2):                                          # generated, then cached
        done = subprocess.run([sys.executable, "-c", code, str(site),
                               str(tmp_path / "my_model.py")], capture_output=True,
                              text=True, env=env, timeout=300, cwd=tmp_path)
        assert done.returncode == 0 and done.stdout == "user_ball\n", done.stderr


# entries another user could have written (issue 34, item 10)

def planted(cache: Path, path: Path, marker: Path) -> Path:
    """The entry of ``path`` replaced by a well-formed one (checksum right) whose code
    writes ``marker``: what someone sharing the cache directory could put there."""
    fresh_load(path)
    (entry,) = cache.glob("model-*.py")
    key = entry.name[len("model-"):-len(".py")]
    codecache.write_cached(key, f"open({str(marker)!r}, 'w').close()\n")
    return entry


@pytest.mark.parametrize("how", ["owned by another user", "writable by group or others"])
def test_an_entry_another_user_could_have_written_is_not_executed(tmp_path, cache, how):
    import os

    path = write_model(tmp_path / "m", 1.0)
    marker = tmp_path / "executed"
    entry = planted(cache, path, marker)
    if how == "owned by another user":
        if os.geteuid() != 0:
            pytest.skip("giving a file to another user needs root")
        os.chown(entry, 54321, -1)
    else:
        entry.chmod(0o666)
    with pytest.warns(codecache.CodeCacheWarning, match=how):
        assert fresh_load(path).name == "cached_ball"
    assert not marker.exists() and runs(path) == 2
    st = entry.stat()                                   # replaced by this user's own entry
    assert st.st_uid == os.geteuid() and not st.st_mode & 0o022
    fresh_load(path)
    assert runs(path) == 2


def test_an_entry_that_is_a_symbolic_link_is_replaced_once(tmp_path, cache, recwarn):
    import warnings

    path = write_model(tmp_path / "m", 1.0)
    marker = tmp_path / "executed"
    entry = planted(cache, path, marker)
    target = tmp_path / "elsewhere.py"
    entry.rename(target)
    entry.symlink_to(target)
    kept = target.read_bytes()
    with pytest.warns(codecache.CodeCacheWarning, match="is a symbolic link"):
        assert fresh_load(path).name == "cached_ball"
    assert not marker.exists() and not entry.is_symlink() and target.read_bytes() == kept
    with warnings.catch_warnings():
        warnings.simplefilter("error", codecache.CodeCacheWarning)    # not on every run
        fresh_load(path)
    assert runs(path) == 2


def test_entries_are_never_group_writable_under_a_permissive_umask(tmp_path, cache):
    import os
    import warnings

    old = os.umask(0o002)
    try:
        path = write_model(tmp_path / "m", 1.0)
        fresh_load(path)
    finally:
        os.umask(old)
    (entry,) = cache.glob("model-*.py")
    assert not entry.stat().st_mode & 0o022
    with warnings.catch_warnings():
        warnings.simplefilter("error", codecache.CodeCacheWarning)
        fresh_load(path)
    assert runs(path) == 1


def test_modules_the_process_imported_from_the_models_tree_stay_its_own(tmp_path, cache,
                                                                      monkeypatch):
    """A model in the checkout root has the test modules in its tree: they are set aside
    for the build (imported afresh if it imports them) and put back after it, the same
    objects (a worker pool pickles their functions by name)."""
    import importlib

    path = write_model(tmp_path / "m", 1.0)
    (tmp_path / "m" / "sqp34_mine.py").write_text("VALUE = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path / "m"))
    importlib.invalidate_caches()
    mine = importlib.import_module("sqp34_mine")
    try:
        fresh_load(path)
        assert sys.modules["sqp34_mine"] is mine
    finally:
        sys.modules.pop("sqp34_mine", None)

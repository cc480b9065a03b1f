"""A model file's generated module is executed from its file in the code cache, so that its
solves run on the compiled (numba) kernels (sqp_robust.compiled.modulefile, issue 33)."""

import dataclasses
import os
import pickle
import sys
import warnings
from pathlib import Path

import pytest

import sqp_robust as sr
from sqp_robust import kernels
from sqp_robust.compiled import codecache, usermodel
from sqp_robust.problem import TubeOptions
from test_codecache import write_model as codecache_model  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"


@pytest.fixture
def cache(tmp_path, monkeypatch):
    directory = tmp_path / "cache"
    monkeypatch.setenv("SQP_ROBUST_CACHE_DIR", str(directory))
    monkeypatch.setenv(kernels.ENV_VAR, "auto")
    monkeypatch.setattr(usermodel, "_CACHE", {})       # a fresh process each time
    return directory


def write_model(directory: Path, probe: str = "pass") -> Path:
    """test_codecache's model file, ``probe`` run first in its build_model()."""
    path = codecache_model(directory, 1.0)
    path.write_text(path.read_text().replace("def build_model():\n",
                                             f"def build_model():\n    {probe}\n", 1))
    return path


def fresh_load(path: Path):
    usermodel._CACHE.clear()
    return usermodel.load_model_file(path)


def in_cache(model, cache: Path) -> bool:
    where = Path(model.module.__file__)
    return where.parent == cache / "modules" and where.read_text() == \
        model.module.GENERATED_SOURCE


def test_a_model_files_module_is_executed_from_its_file_in_the_cache(tmp_path, cache):
    path = write_model(tmp_path / "m")
    first = fresh_load(path)
    assert in_cache(first, cache)
    assert first.module.__name__ in sys.modules           # numba rebuilds by module name
    module_dir = cache / "modules"
    assert (os.stat(module_dir).st_mode & 0o777) == 0o700
    assert (os.stat(module_dir / "__pycache__").st_mode & 0o777) == 0o700
    second = fresh_load(path)                              # from the cache entry: same file
    assert second.module.__file__ == first.module.__file__
    assert second.module.SOURCE_SHA1 == first.module.SOURCE_SHA1


def test_a_damaged_module_file_is_rewritten(tmp_path, cache):
    path = write_model(tmp_path / "m")
    where = Path(fresh_load(path).module.__file__)
    where.write_text(where.read_text()[:100])              # truncated
    model = fresh_load(path)
    assert in_cache(model, cache) and Path(model.module.__file__) == where


def test_a_build_that_is_not_cached_still_runs_from_its_module_file(tmp_path, cache):
    """The module file is named by its content's SHA-1, so it is never stale: an unknowable
    build (here: a host name looked up) is generated in every run, its compiled kernels kept."""
    path = write_model(tmp_path / "m", "__import__('socket').getaddrinfo('localhost', None)")
    with pytest.warns(codecache.CodeCacheWarning, match="looked up a host"):
        model = fresh_load(path)
    assert not list(cache.glob("model-*.py")) and in_cache(model, cache)


@pytest.mark.parametrize("how", ["group_writable", "symlink"])
def test_a_cache_directory_others_could_write_runs_on_numpy_with_one_warning(tmp_path,
                                                                             monkeypatch, how):
    shared = tmp_path / "shared"
    shared.mkdir()
    if how == "group_writable":
        os.chmod(shared, 0o775)
        directory = shared
    else:
        directory = tmp_path / "link"
        directory.symlink_to(shared)
        (shared / "modules").mkdir(mode=0o700)
        os.symlink(tmp_path, shared / "modules" / "__pycache__")
    monkeypatch.setenv("SQP_ROBUST_CACHE_DIR", str(directory))
    monkeypatch.setattr(usermodel, "_CACHE", {})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = fresh_load(write_model(tmp_path / "m"))
    assert not os.path.isfile(model.module.__file__) and not kernels.is_usable(model)
    messages = [str(w.message) for w in caught]
    assert len(messages) == 1 and "it runs on the NumPy reference" in messages[0]


def test_a_cache_directory_that_is_a_link_to_a_private_one_is_used(tmp_path, monkeypatch):
    (tmp_path / "disk").mkdir(mode=0o700)
    (tmp_path / "link").symlink_to(tmp_path / "disk")     # e.g. ~/.cache on another disk
    monkeypatch.setenv("SQP_ROBUST_CACHE_DIR", str(tmp_path / "link"))
    monkeypatch.setattr(usermodel, "_CACHE", {})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = fresh_load(write_model(tmp_path / "m"))
    assert in_cache(model, tmp_path / "disk")


def test_the_cache_switched_off_builds_in_memory_quietly(tmp_path, monkeypatch):
    monkeypatch.setenv("SQP_ROBUST_CACHE_DIR", "off")
    monkeypatch.setattr(usermodel, "_CACHE", {})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = fresh_load(write_model(tmp_path / "m"))
    assert not os.path.isfile(model.module.__file__) and not kernels.is_usable(model)


def test_a_worker_loads_the_model_from_the_same_module_file(tmp_path, cache):
    from sqp_robust.analysis.model_ref import ModelRef, load_model_source

    model = fresh_load(write_model(tmp_path / "m"))
    ref = pickle.loads(pickle.dumps(ModelRef.of(model, None)))
    load_model_source.cache_clear()
    remote = ref.load()
    assert remote.module.__file__ == model.module.__file__


def test_without_numba_a_model_file_runs_on_numpy_quietly(tmp_path, cache, monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)        # numba cannot be imported
    kernels._compiled.cache_clear()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            model = fresh_load(write_model(tmp_path / "m"))
        assert not kernels.available() and not kernels.is_usable(model)
    finally:
        kernels._compiled.cache_clear()


# ---------------------------------------------------------------------------------------
# the corpus's model files: compiled when numba is installed, the NumPy plan exactly

@pytest.fixture
def compiled(monkeypatch):
    """The session's code cache (tests/conftest.py: its generated code and numba's cache
    shared with the other tests of the corpus's models), the compiled kernels requested."""
    monkeypatch.setenv(kernels.ENV_VAR, "auto")


def corpus_problem(problem_file: str, model_file: str):
    model = usermodel.load_model_file(EXAMPLES / model_file)
    return model, sr.load_problem(str(EXAMPLES / problem_file), model=model)


def test_a_model_files_solve_runs_on_the_compiled_kernels(compiled, monkeypatch):
    pytest.importorskip("numba")
    model, problem = corpus_problem("pogo_cart.json", "pogo_cart.py")
    assert kernels.is_usable(model)
    assert all(kernels.mode_kernels(model, mode) is not None for mode in model.modes)
    calls = []
    original = kernels.ModeKernels.stage_points
    monkeypatch.setattr(kernels.ModeKernels, "stage_points",
                        lambda self, *a, **k: calls.append(1) or original(self, *a, **k))
    result = sr.solve(problem, "nominal")
    assert result.success and len(calls) > 0


@pytest.mark.parametrize("problem_file, model_file, formulation", [
    pytest.param("pogo_cart.json", "pogo_cart.py", "contact_robust",
                 marks=pytest.mark.slow),       # NumPy's contact-robust solve: minutes
    ("spring_leg_hopper.json", "spring_leg_hopper.py", "first_order"),
    ("biped_step.json", "biped_step.py", "first_order"),
])
def test_the_compiled_plan_is_the_numpy_plan(compiled, monkeypatch, problem_file, model_file,
                                             formulation):
    pytest.importorskip("numba")
    model, problem = corpus_problem(problem_file, model_file)
    assert kernels.is_usable(model)
    if formulation == "first_order":
        problem = problem.first_order()
    elif problem.tube_options.is_first_order:              # as the corpus solves it
        problem = dataclasses.replace(problem, tube_options=TubeOptions.contact_robust())
    compiled = sr.solve(problem, "robust")
    monkeypatch.setenv(kernels.ENV_VAR, "numpy")
    assert not kernels.is_usable(model)
    reference = sr.solve(problem, "robust")
    assert compiled.status == reference.status == "solved"
    assert compiled.iterations == reference.iterations
    assert abs(compiled.cost - reference.cost) <= 1e-9 * max(1.0, abs(reference.cost))

"""A picklable reference to the model a Monte Carlo chunk replays on: a built-in name, or a
model file with the SHA1 of its generated code (checked when a worker loads it)."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Optional

from sqp_robust.analysis.sampling import (  # noqa: F401
    SAMPLINGS,
    X0_SEED_OFFSET,
    sample_initial_states,
    sample_parameters,
)
from sqp_robust.compiled.model import CompiledModel, load_model


@dataclass(frozen=True)
class ModelRef:
    """How a worker finds the model: a built-in ``name``; or a user model's generated NumPy
    ``source`` (what travels to other processes and machines: no SymPy, and the model file is
    not executed there) with its SHA1 ``code_sha1``, checked on load; or, without source, a
    ``model_file`` whose generated code must have that SHA1.  ``compiled`` (not pickled)
    short-cuts the load in the process that built the reference."""

    name: str
    model_file: Optional[str] = None
    code_sha1: Optional[str] = None
    compiled: Optional[CompiledModel] = field(default=None, compare=False, repr=False)
    source: Optional[str] = field(default=None, compare=False, repr=False)

    @classmethod
    def of(cls, model: CompiledModel, model_file: Optional[str] = None) -> "ModelRef":
        builtin = model.module.__name__ == f"sqp_robust.models.generated.{model.name}"
        source = None if builtin else getattr(model.module, "GENERATED_SOURCE", None)
        return cls(model.name, model_file, getattr(model.module, "SOURCE_SHA1", None), model,
                   source)

    @property
    def builtin(self) -> bool:
        return self.model_file is None and self.source is None

    def load(self) -> CompiledModel:
        if self.compiled is not None:
            return self.compiled
        if self.source is not None:
            return load_model_source(self.name, self.source, self.code_sha1)
        if self.builtin:
            return load_model(self.name)
        return load_model_file_checked(self.model_file, self.code_sha1)

    def __getstate__(self):
        if self.compiled is not None and self.builtin and \
                self.compiled.module.__name__ != f"sqp_robust.models.generated.{self.name}":
            raise TypeError(f"model {self.name} is neither built in nor from a model file; it "
                            "cannot be sent to another process")
        return {"name": self.name, "model_file": self.model_file, "code_sha1": self.code_sha1,
                "compiled": None, "source": self.source}

    def __setstate__(self, state):
        for key, value in state.items():
            object.__setattr__(self, key, value)


@functools.lru_cache(maxsize=8)
def load_model_file_checked(path: str, code_sha1: Optional[str]) -> CompiledModel:
    from sqp_robust.compiled.usermodel import load_model_file

    model = load_model_file(path)
    found = getattr(model.module, "SOURCE_SHA1", None)
    if code_sha1 is not None and found != code_sha1:
        raise ValueError(f"model file {path}: its generated code has SHA1 {found}, the plan "
                         f"was made with {code_sha1}")
    return model


@functools.lru_cache(maxsize=8)
def load_model_source(name: str, source: str, code_sha1: Optional[str]) -> CompiledModel:
    """A user model from its generated source (per-process memo: compiled once per worker)."""
    import hashlib

    found = hashlib.sha1(source.encode("utf-8")).hexdigest()
    if code_sha1 is not None and found != code_sha1:
        raise ValueError(f"model {name}: the generated source received has SHA1 {found}, the "
                         f"plan was made with {code_sha1}")
    return CompiledModel(_module_of(source, name, found))


def _module_of(source: str, name: str, sha1: str):
    """The module of a user model's generated source: from its file in the code cache when
    it can be used (the compiled kernels then run, their numba cache shared with the process
    that made the plan: :mod:`sqp_robust.compiled.modulefile`), else built in memory (the
    NumPy reference; the process that loaded the model has said so)."""
    from sqp_robust.compiled.codecache import cache_dir
    from sqp_robust.compiled.modulefile import ModuleFileUnavailable, module_from_file
    from sqp_robust.compiled.usermodel import module_from_source

    try:
        return module_from_file(source, cache_dir())
    except ModuleFileUnavailable:
        return module_from_source(source, f"sqp_robust_remote_{name}_{sha1[:12]}",
                                  f"<generated code of model {name}>")

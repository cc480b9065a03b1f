"""Loading a problem: a built-in name (``sqp-robust list``), a JSON path, a dict or a Problem."""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path
from typing import Optional

from sqp_robust.common.io import MAX_PROBLEM_BYTES, JSONInputError, read_json
from sqp_robust.compiled.model import CompiledModel
from sqp_robust.problem.description import Problem, ProblemError
from sqp_robust.problem.fields import short, suggest
from sqp_robust.problem.schema import _resolve_model, problem_from_dict

PROBLEM_DIR = Path(__file__).parent.parent / "problems"      # the built-in problems (package data)


def builtin_problems() -> list[str]:
    return sorted(p.stem for p in PROBLEM_DIR.glob("*.json"))


def builtin_problem_descriptions() -> dict[str, str]:
    """{name: description} of the built-in problems, in name order (the files' own
    ``description``, read without validating the rest)."""
    out = {}
    for name in builtin_problems():
        data = json.loads((PROBLEM_DIR / f"{name}.json").read_text(encoding="utf-8"))
        out[name] = str(data.get("description", ""))
    return out


def load_problem(source, model: Optional[CompiledModel] = None,
                 model_origin: str = "the given model") -> Problem:
    """A problem from a JSON file path, or a built-in problem name (``sqp-robust list``).

    A :class:`Problem` is returned as it is; a dict is validated as a parsed problem file.

    ``model``: a compiled model of the user's own, used instead of a built-in one (see
    :func:`problem_from_dict`).
    """
    if isinstance(source, Problem):
        if model is not None and source.model_override is not model:
            _resolve_model(source.model, model, model_origin)
            return replace(source, model_override=model)
        return source
    if isinstance(source, dict):
        return problem_from_dict(source, model=model, model_origin=model_origin)
    text_source = str(source)
    path = Path(text_source)
    # os.path.exists: False (not an exception) for a path in a directory one cannot enter;
    # read_json then names the permission problem
    if not path.suffix and not os.path.exists(path):
        if text_source not in builtin_problems():
            known = builtin_problems()
            raise ProblemError("problem", f"no file {short(text_source, 80)!r} and no built-in "
                                          f"problem of that name{suggest(text_source, known)} "
                                          f"(built-in: {', '.join(known)})")
        path = PROBLEM_DIR / f"{text_source}.json"
    try:
        data = read_json(path if os.path.exists(path) else text_source, "problem",
                         MAX_PROBLEM_BYTES)
    except JSONInputError as exc:
        raise ProblemError("problem", str(exc)) from None
    return problem_from_dict(data, str(path), model=model, model_origin=model_origin)

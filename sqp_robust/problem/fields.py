"""Reading JSON values with messages that name the field (problem files, results, --init).

Every reader raises :class:`~sqp_robust.problem.description.ProblemError` with the field's
path (``modes[1].input_lower[0]``) and what was found instead (``got a string ('abc')``).
"""

from __future__ import annotations

import difflib
import math
from typing import Any, Optional

import numpy as np

from sqp_robust.problem.description import ProblemError


def short(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else text[:limit] + "…"


def key_path(where: str, key: str) -> str:
    """``where.key`` (or ``where["odd key"]`` for keys that are not plain names)."""
    if isinstance(key, str) and key.isidentifier():
        return f"{where}.{key}" if where else key
    return f"{where or 'problem'}[{short(str(key))!r}]"


def number_text(value) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        if math.isinf(value):
            return "Infinity" if value > 0 else "-Infinity"
        return repr(value)
    text = str(value)
    return text if len(text) <= 20 else f"an integer of {len(text.lstrip('-'))} digits"


def kind_of(value: Any) -> str:
    """What a JSON value is, for messages: ``a string ('abc')``, ``the number 1.5``, …"""
    if isinstance(value, bool):
        return f"a boolean ({'true' if value else 'false'})"
    if value is None:
        return "null"
    if isinstance(value, (int, float)):
        return f"the number {number_text(value)}"
    if isinstance(value, str):
        return f"a string ({short(value, 30)!r})"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return f"a list of {len(value)} item{'s' if len(value) != 1 else ''}"
    return type(value).__name__


def check_keys(obj: Any, allowed: set, where: str, required=()) -> None:
    if not isinstance(obj, dict):
        raise ProblemError(where or "problem", f"expected a JSON object, got {kind_of(obj)}")
    for key in obj:
        if key not in allowed:
            hint = suggest(str(key), allowed) or f" (allowed: {', '.join(sorted(allowed))})"
            raise ProblemError(key_path(where, key), f"unknown key{hint}")
    for key in required:
        if key not in obj:
            raise ProblemError(key_path(where, key), "is required")


def json_number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProblemError(where, f"expected a number, got {kind_of(value)}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        extra = " (NaN and Infinity are not JSON numbers)" if isinstance(value, float) and \
            not math.isfinite(value) else ""
        raise ProblemError(where, f"must be a finite number, got {number_text(value)}{extra}")
    return number


def json_integer(value: Any, where: str, minimum: int, maximum: Optional[int] = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        hint = " (write it without a decimal point or exponent)" if \
            isinstance(value, float) and math.isfinite(value) and value == int(value) else ""
        raise ProblemError(where, f"expected an integer, got {kind_of(value)}{hint}")
    if value < minimum:
        raise ProblemError(where, f"must be at least {minimum}, got {number_text(value)}")
    if maximum is not None and value > maximum:
        raise ProblemError(where, f"must be at most {maximum}, got {number_text(value)}")
    return value


def plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def json_vector(value: Any, where: str, length: int, names=None, expected: str = "") -> np.ndarray:
    """A list of ``length`` finite numbers; ``expected`` says who wants that length."""
    named = f" ({', '.join(names)})" if names else ""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and length == 1:
        value = [value]
    if not isinstance(value, list):
        raise ProblemError(where, f"expected a list of {plural(length, 'number')}{named}, "
                                  f"got {kind_of(value)}")
    if len(value) != length:
        wanted = expected or f"expected {length}"
        raise ProblemError(where, f"has {plural(len(value), 'value')}; {wanted}{named}")
    return np.array([json_number(v, f"{where}[{i}]") for i, v in enumerate(value)], dtype=float)


def json_bounds(value: Any, where: str, length: int, names, expected: str, sign: int) -> np.ndarray:
    """Input bounds: absent, or a list whose entries are numbers or null (unbounded).

    An unbounded entry is also accepted as the float −∞ (lower) / +∞ (upper): that is what
    :meth:`Problem.to_json` holds, and JSON output writes it as null.
    """
    unbounded = sign * np.inf
    if value is None:
        return np.full(length, unbounded)
    if not isinstance(value, list):
        return json_vector(value, where, length, names, expected)
    free = [v is None or (isinstance(v, float) and v == unbounded) for v in value]
    out = json_vector([0.0 if f else v for f, v in zip(free, value)], where, length, names, expected)
    out[np.array(free, dtype=bool)] = unbounded
    return out


def json_string(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value:
        what = "an empty string" if value == "" else kind_of(value)
        raise ProblemError(where, f"expected a non-empty string, got {what}")
    return value


def json_list(value: Any, where: str, what: str) -> list:
    if not isinstance(value, list):
        raise ProblemError(where, f"expected a list of {what}, got {kind_of(value)}")
    return value


def suggest(name: str, known) -> str:
    """`` (did you mean 'x'?)``: a known name that extends ``name`` (``max_iter`` →
    ``max_iterations``), else the closest by difflib, else nothing."""
    known = sorted(str(k) for k in known)
    longer = [k for k in known if len(name) >= 3 and k.startswith(name)]
    near = sorted(longer, key=len)[:1] or difflib.get_close_matches(name, known, n=1)
    return f" (did you mean {near[0]!r}?)" if near else ""

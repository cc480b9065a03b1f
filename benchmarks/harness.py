"""What the benchmarks share: loading a case, timing it on a shared machine, saying which
machine, and writing a result file that is never half-written."""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Callable, Optional

import sqp_robust as sr
from sqp_robust.common.io import write_text_atomic

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
VARIANTS = ROOT / "tests" / "data" / "variants"


def load(source: str, model_file: Optional[str] = None):
    """A problem from a built-in name, a problem JSON path, or ``FILE.json::MODEL.py`` (a user
    model's problem; ``model_file`` is the same as the ``::MODEL.py`` part)."""
    if "::" in source:
        source, model_file = source.split("::", 1)
    if not model_file:
        return sr.load_problem(source)
    from sqp_robust.compiled.usermodel import load_model_file

    return sr.load_problem(source, model=load_model_file(model_file))


def cpu_timed(func: Callable, *args, **kwargs):
    """(CPU seconds of this process, value) of ``func(*args, **kwargs)``: CPU time, because
    the machine is shared and wall time would measure the other sessions too."""
    start = time.process_time()
    value = func(*args, **kwargs)
    return time.process_time() - start, value


def machine() -> dict:
    """The facts a measurement needs beside it: cores, 1-minute load, Python, versions."""
    return {"cpus": os.cpu_count(), "load_average": os.getloadavg()[0],
            "python": platform.python_version(), "sqp_robust": sr.__version__,
            "platform": platform.platform(), "time": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                    time.gmtime())}


def write_json(path, data: dict) -> Path:
    """``data`` as indented JSON at ``path`` (written to a temporary file and renamed)."""
    path = Path(path)
    write_text_atomic(path, json.dumps(data, indent=1, default=_plain) + "\n")
    print(f"wrote {path}", file=sys.stderr)
    return path


def _plain(value):
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON: {type(value).__name__}")

"""Test-session settings: the generated-code cache of user models lives in a temporary
directory (never in the user's ~/.cache), shared by in-process and subprocess CLI runs."""

import os

import pytest


@pytest.fixture(autouse=True, scope="session")
def _private_code_cache(tmp_path_factory):
    previous = os.environ.get("SQP_ROBUST_CACHE_DIR")
    os.environ["SQP_ROBUST_CACHE_DIR"] = str(tmp_path_factory.mktemp("code-cache"))
    yield
    if previous is None:
        os.environ.pop("SQP_ROBUST_CACHE_DIR", None)
    else:
        os.environ["SQP_ROBUST_CACHE_DIR"] = previous

# sqp-robust — everything a newcomer needs, from a machine with only python3.
# `make demo` installs the core and the `fast` extra only (.venv/.core); `make test`, `repro`
# and `codegen` the development extras as well (.venv/.installed: pytest, Pinocchio, Dask).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
CORE := $(VENV)/.core
STAMP := $(VENV)/.installed

.PHONY: demo test repro bench readme codegen clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(CORE): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[fast]'
	touch $(CORE)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev,distributed]'
	touch $(CORE) $(STAMP)

demo: $(CORE)
	$(BIN)/python examples/demo.py
	$(BIN)/python examples/demo_quadruped.py

test: $(STAMP)
	$(BIN)/sqp-robust codegen --check
	$(BIN)/python -m pytest -q -m "not slow"

repro: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,distributed,bench]'
	$(BIN)/python benchmarks/run.py --quadruped
	$(BIN)/python benchmarks/compare_ipopt.py

readme: $(STAMP)
	$(BIN)/python benchmarks/readme_numbers.py --collect

codegen: $(STAMP)
	$(BIN)/sqp-robust codegen

clean:
	rm -rf $(VENV) out .pytest_cache

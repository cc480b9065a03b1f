# sqp-robust — everything a newcomer needs, from a machine with only python3.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test repro bench codegen clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,distributed]'
	touch $(STAMP)

demo: $(STAMP)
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

codegen: $(STAMP)
	$(BIN)/sqp-robust codegen

clean:
	rm -rf $(VENV) out .pytest_cache

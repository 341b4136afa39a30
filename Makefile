# Two commands on a fresh machine:  make demo   and   make test
# Both bootstrap a local virtual environment (.venv) from nothing first.
#
#   make check   the fast tier: every test not marked slow, arm, system or docs (<= 60 s)
#   make test    the whole suite but the exhaustive checks, in two processes (pytest-xdist)
#   make exhaustive  the checks over every float of a range (CI, .ci/run, runs both)
#   make bench   the simulation-core benchmark (benchmarks/bench_sim.py)

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
OUT    ?= out/demo
PYTEST := $(BIN)/python -m pytest
# Two worker processes, tests handed out as workers free up; the session's builds (harness,
# STM32 and PIL images) are made once and shared (tests/conftest.py).
XDIST  := -n 2 --dist worksteal
FAST   := not slow and not arm and not system and not docs and not exhaustive

.PHONY: demo test check exhaustive bench clean venv

venv: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]' -c constraints.txt
	# FMPy validates and simulates the exported FMUs (tests/test_export_fmu.py). Its declared
	# dependencies also pull a cmake wheel (which would shadow the system cmake in the venv)
	# and Jupyter's nbformat, neither used by validate_fmu or simulate_fmu: install it with
	# only what those import.
	$(BIN)/python -m pip install -q --no-deps -c constraints.txt fmpy attrs lxml lark
	touch $@

demo: $(STAMP)
	$(BIN)/lfjc demo --out $(OUT)

test: $(STAMP)
	$(PYTEST) -q $(XDIST) -m "not exhaustive"

exhaustive: $(STAMP)
	$(PYTEST) -q $(XDIST) -m exhaustive

check: $(STAMP)
	$(PYTEST) -q $(XDIST) -m "$(FAST)"

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_sim.py

clean:
	rm -rf build out

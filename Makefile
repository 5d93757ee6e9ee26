# swarm-forage: `make test`, `make reproduce`, `make app`. Needs Python >= 3.12 (Mesa 3.5).
# Interpreter: PYTHON=... if given, else python3.13 / python3.12 on PATH, else pyenv's newest 3.12+.

SHELL := /bin/bash
VENV := .venv
BIN := $(VENV)/bin
# the package and what it needs to run (make reproduce, make app); then the tools to test it
RUN_STAMP := $(VENV)/.installed-run
STAMP := $(VENV)/.installed

define find_python
for p in python3.13 python3.12; do \
  if command -v $$p >/dev/null 2>&1 && $$p -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; then \
    command -v $$p; exit 0; fi; \
done; \
root=$${PYENV_ROOT:-$$HOME/.pyenv}; \
for d in $$(ls -d $$root/versions/3.* 2>/dev/null | sort -t. -k2,2nr -k3,3nr); do \
  if [ -x $$d/bin/python3 ] && $$d/bin/python3 -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; then \
    echo $$d/bin/python3; exit 0; fi; \
done
endef

PYTHON ?= $(shell $(find_python))
# pytest-xdist workers for `make test`: most of the suite's time is numba compiling, one core
# each, so one worker per core (TEST_WORKERS=0 runs it in this process, for pdb)
TEST_WORKERS ?= auto

.PHONY: help venv test lint format reproduce quick app bench browser-deps clean mutation

help:
	@echo "make test        install into .venv and run the tests (what CI runs)"
	@echo "make reproduce   run the paper's protocol and write results/reproduce/"
	@echo "make app         serve the Solara app on http://localhost:8765"
	@echo "make bench       speed of the Mesa driver and the compiled kernel"
	@echo "make lint        ruff check and ruff format --check"

$(RUN_STAMP): pyproject.toml
	@if [ -z "$(PYTHON)" ]; then \
	  echo "error: swarm-forage needs Python 3.12 or newer (Mesa 3.5). Install one (e.g. 'pyenv install 3.13')" \
	       "or point to it: make PYTHON=/path/to/python3.12 $(MAKECMDGOALS)" >&2; exit 2; fi
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null || { \
	  echo "error: $(PYTHON) is $$($(PYTHON) --version 2>&1); swarm-forage needs Python 3.12 or newer" >&2; exit 2; }
	@echo "using $(PYTHON) ($$($(PYTHON) --version))"
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	@# --no-compile: byte-compiling every installed module was most of the install here (89 s
	@# in all with it, 35 s without); Python compiles the modules it imports as it first does
	$(BIN)/python -m pip install --quiet --no-compile -e .
	@touch $(RUN_STAMP)

$(STAMP): $(RUN_STAMP)
	$(BIN)/python -m pip install --quiet --no-compile -e '.[dev]'
	@touch $(STAMP)

venv: $(STAMP)

browser-deps:
	@command -v chromium >/dev/null 2>&1 || [ -x /usr/bin/chromium ] || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing Debian's chromium for the browser test"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium) >/dev/null \
	      || echo "warning: could not install chromium; the browser test will be skipped"; \
	  else echo "note: chromium is missing (apt-get install chromium); the browser test will be skipped"; fi; }

test: $(STAMP) browser-deps
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python tools/lint_imports.py
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadgroup --warm-kernels --durations=15

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python tools/lint_imports.py

format: $(STAMP)
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

reproduce: $(RUN_STAMP)
	$(BIN)/forage reproduce

quick: $(RUN_STAMP)
	$(BIN)/forage reproduce --quick

app: $(RUN_STAMP)
	$(BIN)/forage app

bench: $(STAMP)
	$(BIN)/python benchmarks/speed.py $(if $(QUICK),--quick)
	$(if $(AGAINST),$(BIN)/python benchmarks/against.py $(AGAINST))

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info .pytest_cache .ruff_cache
	find . -name __pycache__ -type d -prune -exec rm -rf {} +

mutation: $(STAMP)
	tools/mutation.sh $(MUTATION_DIR)

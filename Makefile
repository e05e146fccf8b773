# Thin wrappers over `fcg` and pytest. `make demo` and `make test` each set up what is missing.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
FCG := $(VENV)/bin/fcg
STAMP := $(VENV)/.installed-stamp
SYSTAMP := $(VENV)/.system-stamp
export MPLBACKEND := Agg
export JAX_PLATFORMS ?= cpu

.PHONY: setup system-deps test test-all demo lint bench clean-venv

setup: $(STAMP) $(SYSTAMP)

# Python environment: rebuilt when the dependency list changes.
$(STAMP): pyproject.toml setup.py
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	@touch $@

# System packages (Debian): headless Chromium for the browser tests, OSMesa for offscreen MuJoCo
# rendering. Skipped when present.
$(SYSTAMP): $(STAMP)
	@if ! command -v chromium >/dev/null 2>&1; then \
	  if command -v apt-get >/dev/null 2>&1; then \
	    echo "installing chromium (browser tests)"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null; \
	  else echo "warning: no apt-get; browser tests will be skipped"; fi; \
	fi
	@if ! ldconfig -p 2>/dev/null | grep -q libOSMesa; then \
	  if command -v apt-get >/dev/null 2>&1; then \
	    echo "installing libosmesa6 (headless MuJoCo rendering: fcg robot show)"; \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libosmesa6 >/dev/null; \
	  else echo "warning: no apt-get; fcg robot show needs MUJOCO_GL=egl"; fi; \
	fi
	@touch $@

test: setup
	$(PY) -m pytest -q

test-all: setup
	$(PY) -m pytest -q -m ""

demo: setup
	$(FCG) --version
	$(FCG) train --preset smoke --dry-run
	$(FCG) runs ls

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean-venv:
	rm -rf $(VENV)

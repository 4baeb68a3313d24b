# Set-up on a fresh machine: `make quickstart` (main job) and `make test` (tests).
#
# torch: TORCH_PIN is what pip installs first (a requirement such as torch==2.13.0, or the path of
# a wheel file) and TORCH_INDEX, when set, the only index pip looks in for it. With the defaults
# pip takes torch==2.13.0 from its configured indexes: on PyPI (Linux x86-64) that is the CUDA build,
# a 527 MB wheel plus the CUDA libraries it pulls in; it is the CPU build only where pip finds a CPU
# wheel first (as on this project's machines, whose pip config lists local wheels). For the CPU build
# anywhere:   make quickstart TORCH_INDEX=https://download.pytorch.org/whl/cpu
# The package itself accepts any torch>=2.2.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
TORCH_PIN ?= torch==2.13.0
TORCH_INDEX ?=

.PHONY: venv install install-test quickstart test lint bench clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "$(TORCH_PIN)" $(if $(TORCH_INDEX),--index-url "$(TORCH_INDEX)")
	$(PY) -m pip install -q -e .
	touch $@

$(VENV)/.installed-test: $(VENV)/.installed
	$(PY) -m pip install -q -e ".[test]"
	touch $@

install: $(VENV)/.installed

install-test: $(VENV)/.installed-test

# Replaces an earlier runs/quickstart; `.venv/bin/spaformer quickstart --resume` continues one instead.
quickstart: install
	$(VENV)/bin/spaformer quickstart

test: install-test
	$(PY) -m ruff check src tests benchmarks
	$(PY) -m pytest

lint: install-test
	$(PY) -m ruff check src tests benchmarks

bench: install-test
	$(PY) benchmarks/run_all.py

clean:
	rm -rf $(VENV) runs data

# Set-up and main jobs. `make demo` runs the main job, `make test` every test.
# Both install what is missing (Debian packages, .venv, the package) and skip what is present.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
BUILD_DIR := build/dev
TORCH_VERSION := 2.13.0
# A local wheel directory is used when present (the CPU wheel of torch lies there).
WHEELS ?= /opt/wheels
FIND_LINKS := $(if $(wildcard $(WHEELS)),--find-links $(WHEELS),)
SOURCES := $(shell find cpp bindings python cmake -type f \( -name '*.cpp' -o -name '*.hpp' -o -name '*.h' -o -name '*.py' -o -name '*.pyi' -o -name 'py.typed' \) 2>/dev/null) CMakeLists.txt pyproject.toml
STAMPS := build/stamps

.PHONY: all setup system venv install demo test test-cpp test-python smoke bench clean

all: install

system: $(STAMPS)/system
$(STAMPS)/system: scripts/install_system_deps.sh
	@mkdir -p $(STAMPS)
	bash scripts/install_system_deps.sh
	@touch $@

venv: $(STAMPS)/venv
$(STAMPS)/venv: pyproject.toml | $(STAMPS)/system
	@mkdir -p $(STAMPS)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	@# torch first, pinned, from the CPU wheel: a loose request would pull a CUDA build.
	$(PY) -c "import torch, sys; sys.exit(torch.__version__.split('+')[0] != '$(TORCH_VERSION)')" 2>/dev/null \
	  || $(PIP) install -q $(FIND_LINKS) torch==$(TORCH_VERSION)
	$(PIP) install -q $(FIND_LINKS) "scikit-build-core>=0.10" "pybind11>=2.12" "numpy>=1.24" \
	  "matplotlib>=3.7" "pillow>=9" "pyyaml>=6" "gymnasium>=0.29" "osqp>=1.0" \
	  "pytest>=7" "hypothesis>=6" "stable-baselines3>=2.3" "tensorboard>=2.14" "ray>=2.9"
	@touch $@

# The package, built once in build/dev with the C++ units on, so ctest reuses the build.
install: $(STAMPS)/install
$(STAMPS)/install: $(SOURCES) | $(STAMPS)/venv
	$(PIP) install -q --no-build-isolation $(FIND_LINKS) \
	  -Cbuild-dir=$(BUILD_DIR) -Ccmake.define.CDHSSRL_BUILD_TESTS=ON .
	@touch $@

demo: install
	$(VENV)/bin/cdhssrl demo --out out/demo

test-cpp: install
	ctest --test-dir $(BUILD_DIR) --output-on-failure -j2

test-python: install
	$(PY) -m pytest -q -p no:cacheprovider

test: install
	@set -o pipefail; rc=0; \
	ctest --test-dir $(BUILD_DIR) --output-on-failure -j2 || rc=1; \
	($(PY) -m pytest -q -p no:cacheprovider) || rc=1; \
	exit $$rc

# every table and figure at the smoke preset (a pipeline check: values are not results)
smoke: install
	$(VENV)/bin/cdhssrl reproduce --preset smoke --workers 2 --out out/reproduce-smoke

bench: install
	$(PY) benchmarks/bench_planner.py

clean:
	rm -rf build out

# Two commands: `make demo` (quick leaderboard on robosuite) and `make test`.
# Both create .venv and install everything they need on a fresh machine.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
export NUMBA_CACHE_DIR ?= $(CURDIR)/.numba_cache

.PHONY: setup test demo bench clean vulkan docs browser

# SAPIEN (ManiSkill) needs a Vulkan device even on CPU: Debian 12's Mesa 22 lavapipe lacks an
# extension it needs, Mesa 25 from bookworm-backports works (software rendering, llvmpipe).
vulkan:
	@v=$$(dpkg-query -W -f='$${Version}' mesa-vulkan-drivers 2>/dev/null); \
	if dpkg --compare-versions "$$v" ge 23 2>/dev/null; then exit 0; fi; \
	if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && grep -q bookworm /etc/os-release; then \
		echo "installing Mesa's Vulkan driver from bookworm-backports (ManiSkill needs it)"; \
		echo "deb http://deb.debian.org/debian bookworm-backports main" > /etc/apt/sources.list.d/bookworm-backports.list; \
		apt-get update -q >/dev/null && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -q -t bookworm-backports mesa-vulkan-drivers libvulkan1 >/dev/null; \
	else \
		echo "ManiSkill needs a Vulkan driver (Mesa >= 23 lavapipe on a CPU machine): install mesa-vulkan-drivers and libvulkan1"; \
	fi

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# the CPU build of torch first: a bare torch requirement would pull a multi-GB CUDA build
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e ".[dev,maniskill,ray,docs]"
	touch $(STAMP)

setup: vulkan $(STAMP)

# headless Chromium (Debian's package) for the documentation site's browser tests (tests/docs)
browser:
	@if command -v chromium >/dev/null; then exit 0; fi; \
	if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		echo "installing Debian's chromium (the documentation site's browser tests need it)"; \
		apt-get update -q >/dev/null && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >/dev/null; \
	else \
		echo "the documentation site's browser tests need headless Chromium: install the chromium package"; \
	fi

# the documentation site (Sphinx, furo, MyST) into docs/_build/html, warnings as errors; the task
# images and videos are rendered into docs/_generated/ only where missing
define build_docs
	$(BIN)/python docs/generate.py
	$(BIN)/sphinx-build -W --keep-going -q -b html docs docs/_build/html
endef

docs: setup
	$(build_docs)

# lint first (ruff: pycodestyle, pyflakes, import order; configured in pyproject.toml), then the tests
test: setup browser
	$(BIN)/ruff check .
	$(build_docs)
	$(BIN)/python -m pytest -q

# every core of the machine: one worker process per core (--jobs 1 is the in-process run)
demo: setup
	$(BIN)/vilc-bench --profile quick --jobs $$(nproc)

bench: setup
	$(BIN)/python benchmarks/env_speed.py

clean:
	rm -rf $(VENV) .numba_cache results

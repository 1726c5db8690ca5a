# Two commands for a fresh machine with Python 3.11+:
#   make demo   set up everything and run thesis case x3(0) through the node graph
#   make test   set up everything and run the whole test suite
# Both are idempotent: the virtual environment is rebuilt only when requirements.lock
# changes, the workspace only when a package's manifest or setup files change
# (Python sources are symlinked into install/).
#   make docs   build the documentation (docs/, Sphinx + MyST) to build/docs/html; any warning fails
#   make lock   regenerate requirements.lock (exact versions with hashes) from requirements.txt
# Every install is from requirements.lock, with --require-hashes, so two machines get the
# same environment; a requirements.txt changed since the lock was made stops make with one line.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
DEPS_STAMP := $(VENV)/.deps-installed
LOCK := requirements.lock
# pip-compile (pip-tools, itself installed from the lock) for this Python: hashes of every
# file of each pinned release, pip and setuptools pinned too, no index or find-links lines
LOCK_FLAGS := --generate-hashes --allow-unsafe --strip-extras --no-emit-index-url --no-emit-find-links --quiet
BUILD_STAMP := install/.built
PKG_FILES := $(wildcard config/*.yaml) $(shell find src -name package.xml -o -name setup.py -o -name setup.cfg -o -path '*/resource/*' -type f 2>/dev/null)
ENV := source tools/env.sh &&

.PHONY: setup build firmware demo test bench docs clean lock

setup: $(DEPS_STAMP)

$(DEPS_STAMP): requirements.txt $(LOCK)
	@$(PYTHON) tools/lockcheck.py check requirements.txt $(LOCK)
	@$(MAKE) --no-print-directory venv-from-lock
	touch $@

# the virtual environment, installed from the lock (no freshness check: `make lock` uses it)
.PHONY: venv-from-lock
venv-from-lock:
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "Python 3.11 or newer is needed (ROS 2 Jazzy wheels are cp311/cp312)")'
	test -x $(VPY) || $(PYTHON) -m venv $(VENV) || { rm -rf $(VENV); \
	  echo "make: cannot create a virtual environment; on Debian/Ubuntu: sudo apt install python3-venv" >&2; exit 1; }
	$(VPY) -m pip install --quiet --require-hashes -r $(LOCK)

lock:
	@test -f $(LOCK) || { echo "make: $(LOCK) is missing; restore it with git checkout first (it holds the lock tool)" >&2; exit 1; }
	@$(MAKE) --no-print-directory venv-from-lock
	$(VPY) -m piptools compile $(LOCK_FLAGS) --output-file $(LOCK) requirements.txt
	$(PYTHON) tools/lockcheck.py stamp requirements.txt $(LOCK)

build: $(BUILD_STAMP)

$(BUILD_STAMP): $(DEPS_STAMP) $(PKG_FILES)
	source $(VENV)/bin/activate && export AMENT_PREFIX_PATH="$$PWD/$(VENV)" && \
	  flock /tmp/underact-colcon-$$(echo $$PWD | md5sum | cut -c1-8).lock \
	  colcon --log-base log build --symlink-install --base-paths src
	touch $@

demo: $(BUILD_STAMP)
	$(ENV) python -m underact_bringup.demo

# The firmware core's host build (gcc -Wall -Wextra -Werror, then gcc -fanalyzer); the
# differential tests and board_emulator --firmware c load firmware/build/libboardcore.so.
firmware:
	$(MAKE) -C firmware

# Two workers (pytest-xdist), each taking a whole test file at a time so that a module's
# graph fixture stays in one process; each worker claims a ROS domain of its own
# (conftest.py).  PYTEST_WORKERS=0 runs the suite in this one process.
PYTEST_WORKERS ?= 2
test: $(BUILD_STAMP) firmware
	$(ENV) python -m pytest $(if $(filter-out 0,$(PYTEST_WORKERS)),-n $(PYTEST_WORKERS) --dist loadfile)

bench: $(BUILD_STAMP)
	$(ENV) cd bench && for b in bench_*.py; do echo "== $$b"; python $$b || exit 1; done

# The documentation: every warning is an error (-W, all of them reported: --keep-going), -n
# reports every unresolved reference, and -E rereads every page so a warning of an unchanged
# page is not hidden by the last build's cache.  A link to a missing page or heading warns
# (docs/conf.py gives every heading an anchor).
DOCS_OUT := build/docs/html
docs: $(DEPS_STAMP)
	$(VPY) -m sphinx -E -W --keep-going -n -q -b html docs $(DOCS_OUT)
	@echo "docs: $(DOCS_OUT)/index.html"

clean:
	rm -rf build install log
	$(MAKE) -C firmware clean

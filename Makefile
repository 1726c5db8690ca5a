# Two commands for a fresh machine with Python 3.11+:
#   make demo   set up everything and run thesis case x3(0) through the node graph
#   make test   set up everything and run the whole test suite
# Both are idempotent: the virtual environment is rebuilt only when requirements.txt
# changes, the workspace only when a package's manifest or setup files change
# (Python sources are symlinked into install/).
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
DEPS_STAMP := $(VENV)/.deps-installed
BUILD_STAMP := install/.built
PKG_FILES := $(wildcard config/*.yaml) $(shell find src -name package.xml -o -name setup.py -o -name setup.cfg -o -path '*/resource/*' -type f 2>/dev/null)
ENV := source tools/env.sh &&

.PHONY: setup build firmware demo test bench clean

setup: $(DEPS_STAMP)

$(DEPS_STAMP): requirements.txt
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "Python 3.11 or newer is needed (ROS 2 Jazzy wheels are cp311/cp312)")'
	test -x $(VPY) || $(PYTHON) -m venv $(VENV) || { rm -rf $(VENV); \
	  echo "make: cannot create a virtual environment; on Debian/Ubuntu: sudo apt install python3-venv" >&2; exit 1; }
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet -r requirements.txt
	touch $@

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

test: $(BUILD_STAMP) firmware
	$(ENV) python -m pytest

bench: $(BUILD_STAMP)
	$(ENV) cd bench && for b in bench_*.py; do echo "== $$b"; python $$b || exit 1; done

clean:
	rm -rf build install log
	$(MAKE) -C firmware clean

# Two entry points for a fresh machine (both idempotent, see README):
#   make demo  - set up .venv, build with colcon, run the main job
#   make test  - set up the same way, lint, run the whole test suite
# For development: make lint, make test-unit (the tests without DDS not marked slow; the nodes' unit
# tests import the interface package, so it builds first when sources changed).
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
INSTALL_STAMP := install/.built
INTERFACE_FILES := fsp_interfaces/package.xml fsp_interfaces/CMakeLists.txt \
	$(wildcard fsp_interfaces/action/*.action fsp_interfaces/srv/*.srv fsp_interfaces/msg/*.msg)

.PHONY: setup build lint demo test test-unit bench report docs clean

setup: $(STAMP)

# The wheels' exported CMake targets name the include directories of the machine they were built
# on; fix_cmake_includes.py points them at this interpreter's (fsp_interfaces does not configure
# otherwise).
$(STAMP): requirements.txt scripts/fix_cmake_includes.py
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet -r requirements.txt 2>&1 | { grep -v "^WARNING: Location" || true; }
	$(VPY) scripts/fix_cmake_includes.py
	touch $@

build: $(INSTALL_STAMP)

# Both packages: fsp_ros (this directory) and the interface package fsp_interfaces inside it, which
# colcon does not discover by itself in a package's directory. CMake finds the ROS packages of
# .venv through AMENT_PREFIX_PATH (the wheels install their ament index in .venv/share).
$(INSTALL_STAMP): $(STAMP) setup.py setup.cfg package.xml $(shell find fsp_ros config -name '*.py' -o -name '*.yaml' -o -name '*.xml' -o -name '*.rviz') $(INTERFACE_FILES)
	source $(VENV)/bin/activate && export AMENT_PREFIX_PATH="$${AMENT_PREFIX_PATH:+$$AMENT_PREFIX_PATH:}$(CURDIR)/$(VENV)" && \
		colcon --log-base log build --paths . fsp_interfaces --build-base build \
		--install-base install --event-handlers console_cohesion- summary-
	touch $@

demo: build
	source $(VENV)/bin/activate && source install/setup.bash && python -m fsp_ros demo

# The gate before any test: ruff with the rule set in pyproject.toml, mypy strict on the ROS-free
# rooms (core/, learning/) and with its defaults on the whole package.
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy --strict fsp_ros/core fsp_ros/learning
	$(VENV)/bin/mypy fsp_ros

# The fault tests run twice: with Fast DDS's defaults, and with the shipped loopback profile for
# crash recovery (a profile is read once per process, hence the second pytest).
test: lint build
	source $(VENV)/bin/activate && source install/setup.bash && python -m pytest test
	source $(VENV)/bin/activate && source install/setup.bash && \
		FASTRTPS_DEFAULT_PROFILES_FILE=$(CURDIR)/install/fsp_ros/share/fsp_ros/config/fastdds_loopback_udp.xml \
		python -m pytest test/integration/test_faults.py

test-unit: build
	source $(VENV)/bin/activate && source install/setup.bash && python -m pytest test -m "not integration and not slow"

bench: build
	source $(VENV)/bin/activate && source install/setup.bash && python -m fsp_ros bench

report: build
	source $(VENV)/bin/activate && source install/setup.bash && python -m fsp_ros report --out report

# The parameter reference, generated from the nodes' parameter specs (a test checks it is current).
docs: build
	source $(VENV)/bin/activate && source install/setup.bash && python -m fsp_ros docs --out doc/parameters.md

clean:
	rm -rf build install log $(VENV)

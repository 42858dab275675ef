# The single install path: on a fresh machine `make test` (or `make main`) is all it takes.
# Needs only python3 with venv; everything else comes from requirements.txt into .venv.

SHELL := bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := test
.DELETE_ON_ERROR:

PYTHON ?= python3
PIP_VERSION := 26.3
VENV := .venv
VPY := $(VENV)/bin/python
PKGS := quad_common quad_ros quad_dynamics quad_sensors quad_reference quad_position_ctrl quad_attitude_ctrl quad_rotorpy quadsim

# Every target (and every test) runs against the ROS installed in .venv.
export AMENT_PREFIX_PATH := $(abspath $(VENV))
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp

# Re-install when the pins, any package's metadata or this recipe change.
SETUP_FILES := Makefile $(foreach p,$(PKGS),src/$(p)/setup.py src/$(p)/setup.cfg src/$(p)/package.xml)

.PHONY: setup test test-fast main clean

setup: $(VENV)/.installed

# pip's editable installs (PEP 660) do not install setup.py's data_files, so the ament index
# entries ament_python needs (resource marker, share/<pkg>/package.xml, quadsim's scenarios)
# are symlinked into .venv/share from src/ -- what `colcon build --symlink-install` would do.
# Symlinks keep them live: a new or edited scenario file is seen without reinstalling.
$(VENV)/.installed: requirements.txt $(SETUP_FILES)
	rm -f $@
	[[ -x $(VPY) ]] || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip==$(PIP_VERSION)
	$(VPY) -m pip install --quiet -r requirements.txt
	$(VPY) -m pip install --quiet --no-build-isolation --no-deps $(foreach p,$(PKGS),-e src/$(p))
	mkdir -p $(VENV)/share/ament_index/resource_index/packages
	for p in $(PKGS); do \
	  ln -sfn "$(CURDIR)/src/$$p/resource/$$p" "$(VENV)/share/ament_index/resource_index/packages/$$p"; \
	  mkdir -p "$(VENV)/share/$$p"; \
	  ln -sfn "$(CURDIR)/src/$$p/package.xml" "$(VENV)/share/$$p/package.xml"; \
	done
	ln -sfn "$(CURDIR)/src/quadsim/quadsim/scenarios" "$(VENV)/share/quadsim/scenarios"
	# Byte-compile the sources, as pip does for a package it installs (an editable install does
	# not): the graph's start-up imports them in the launcher and the node server, and a shell with
	# PYTHONDONTWRITEBYTECODE=1 would compile them again at every run (issue 15).
	$(VPY) -m compileall -q $(foreach p,$(PKGS),src/$(p)/$(p)) >/dev/null
	touch $@

# Every test, whatever its tier (conftest.py: unit, graph, slow): in parallel on TEST_WORKERS
# pytest-xdist workers (every multi-process test holds a ROS domain of its own, the single-process
# ones discover nothing beyond their process), then the tests marked `serial` (timing-sensitive)
# alone. pytest's exit code 5 (no test collected) is a failure here, never a silent success; the
# serial phase may select none.
TEST_WORKERS ?= 2
test: setup
	$(VENV)/bin/ruff check .
	rc=0; $(VPY) -m pytest -n $(TEST_WORKERS) --dist worksteal -m "not serial" || rc=$$?; \
	if [[ $$rc -eq 5 ]]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; \
	rs=0; $(VPY) -m pytest -p no:xdist -m serial || rs=$$?; \
	if [[ $$rs -eq 5 ]]; then rs=0; fi; \
	if [[ $$rc -ne 0 ]]; then exit $$rc; fi; \
	exit $$rs

# The inner loop: the unit tier (the pure cores, codecs, validation, scenario loading), well
# under a minute. Not a substitute for `make test`, which CI runs.
test-fast: setup
	rc=0; $(VPY) -m pytest -n $(TEST_WORKERS) -m unit || rc=$$?; \
	if [[ $$rc -eq 5 ]]; then echo "make test-fast: pytest collected no tests" >&2; exit 1; fi; \
	exit $$rc

# The main job: the paper's study as printed, then its flyable variant, each flown through the
# full node graph (five node processes, lockstep) and written as a bag; then the metrics, the
# paper's figures and one HTML report per bag plus a comparison (out/analysis/report.html).
main: setup
	$(VENV)/bin/quadsim run paper-sim --mode processes --bag out/paper-sim --overwrite
	$(VENV)/bin/quadsim run paper-sim-feasible --mode processes --bag out/paper-sim-feasible --overwrite
	rm -rf out/analysis
	$(VENV)/bin/quadsim analyze out/paper-sim out/paper-sim-feasible --out out/analysis

clean:
	rm -rf $(VENV) out build install log .pytest_cache .ruff_cache .hypothesis
	rm -rf src/*/*.egg-info src/*/build
	find . -name __pycache__ -type d -prune -exec rm -rf {} +

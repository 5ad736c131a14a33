# Build, test and demo entry points. Works on a fresh Debian 12 (Python 3.11) as root.
#
#   make venv    create/update .venv from the pinned requirements (idempotent)
#   make deps    install the Debian packages that are missing (libosmesa6, ...)
#   make test    run the whole test suite (unit, graph, packaging)
#   make demo    run scripts/demo.py, outputs in out/demo
#   make lint    ruff check
#   make bench   run scripts/bench.py
#   make colcon  colcon build of the workspace into build/ install/ log/
#   make lock    regenerate requirements-lock.txt from the current .venv
#   make clean   remove build artefacts and outputs (make distclean also removes .venv)

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := test
.DELETE_ON_ERROR:

PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
PIP_VERSION := 26.3
# Rewritten by every successful `make venv`; re-running pip only when one of its
# prerequisites (requirements, lock file, packaging metadata) is newer.
VENV_STAMP := $(VENV)/.requirements.stamp

# The project's own packages, installed editable (--no-deps) into the venv.
PKG_DIRS := src/ipc_core ipc_ros_common hand_sim_pkg surface_normals_pkg disturbance_pkg ipc_controller_pkg ipc_bringup
PKG_META := $(wildcard $(addsuffix /setup.py,$(PKG_DIRS)) $(addsuffix /setup.cfg,$(PKG_DIRS)))

# Debian packages needed at run time: OSMesa for headless MuJoCo rendering (MUJOCO_GL=osmesa).
DEB_PACKAGES := libosmesa6

# Per-test hard timeout [s] (pytest-timeout); override e.g. `make test TEST_TIMEOUT=60`.
TEST_TIMEOUT ?= 600
PYTEST_ARGS ?=

# Environment of every command run from here.
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= osmesa
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: venv deps jit test demo lint bench colcon lock clean distclean

venv: $(VENV_STAMP)

$(VENV_STAMP): requirements.txt requirements-lock.txt $(PKG_META)
	@if ! $(VPY) -c 'import sys' >/dev/null 2>&1; then \
	  if ! $(PYTHON) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then \
	    echo "WARNING: '$(PYTHON)' is not Python 3.11; the pins are made for 3.11" >&2; \
	  fi; \
	  echo "Creating $(VENV) with $$(command -v $(PYTHON))"; \
	  rm -rf $(VENV); \
	  $(PYTHON) -m venv $(VENV) || { \
	    echo "ERROR: '$(PYTHON) -m venv' failed. On Debian install python3-venv:" >&2; \
	    echo "       apt-get install python3-venv   (or: make deps)" >&2; exit 1; }; \
	fi
	$(VPY) -m pip install --quiet --upgrade pip==$(PIP_VERSION)
	$(VPY) -m pip install --quiet -r requirements.txt -c requirements-lock.txt
	PYTHONWARNINGS="ignore:Editable installation" \
	  $(VPY) -m pip install --quiet --no-deps --no-build-isolation $(addprefix -e ,$(PKG_DIRS))
	@touch $@
	@echo "$(VENV) is up to date"

deps:
	@if ! command -v dpkg-query >/dev/null 2>&1; then \
	  echo "make deps: not a Debian system; make sure these are installed: $(DEB_PACKAGES)" >&2; \
	  exit 0; \
	fi; \
	missing=""; \
	for p in $(DEB_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' "$$p" 2>/dev/null | grep -q 'install ok installed' \
	    || missing="$$missing $$p"; \
	done; \
	if ! $(VPY) -c 'import sys' >/dev/null 2>&1 && ! $(PYTHON) -m ensurepip --version >/dev/null 2>&1; then \
	  missing="$$missing python3-venv"; \
	fi; \
	if [ -z "$$missing" ]; then exit 0; fi; \
	if [ "$$(id -u)" = 0 ]; then sudo=""; \
	elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then sudo="sudo -n"; \
	else \
	  echo "make deps: missing Debian packages:$$missing" >&2; \
	  echo "make deps: not root; install them with:" >&2; \
	  echo "    sudo apt-get update && sudo apt-get install -y$$missing" >&2; \
	  echo "make deps: continuing without them (what needs them, e.g. offscreen rendering, will fail)" >&2; \
	  exit 0; \
	fi; \
	echo "Installing Debian packages:$$missing"; \
	export DEBIAN_FRONTEND=noninteractive; \
	$$sudo apt-get update -q; \
	$$sudo apt-get install -y -q --no-install-recommends $$missing

# Compile (or load from numba's on-disk cache) the core's kernels once (controller tick,
# contacts and normals, recording, safety checks), so that no test or node pays the
# first-time compilation (~20 s) inside its own time budget.
jit: venv
	@$(VPY) -c "from ipc_core.loop.runner import InProcessRunner; \
	from ipc_core.loop.scenario import Scenario; \
	from ipc_core.control import safety; from ipc_core.sim import contact_kernels; \
	safety.warm_up(); contact_kernels.warm_up(); \
	r = InProcessRunner(); r.controller.warm_up(); r.run(Scenario('jit', 0.01)); \
	r.sim.contacts(); \
	print(f'core kernels ready: controller tick path {r.controller.tick_path}')"

test: deps venv jit
	$(VPY) -m pytest -q tests --timeout=$(TEST_TIMEOUT) $(PYTEST_ARGS)

demo: deps venv jit
	@mkdir -p out && touch out/COLCON_IGNORE
	$(VPY) scripts/demo.py --out out/demo

lint: venv
	$(VENV)/bin/ruff check .

bench: venv jit
	$(VPY) scripts/bench.py

# Workspace build as a ROS 2 user would do it (then: source install/setup.bash).
colcon: venv
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(VENV)/bin/colcon build --base-paths .

# After editing requirements.txt: resolve it without the old lock, then re-pin the closure.
lock:
	@$(VPY) -c 'import sys' >/dev/null 2>&1 || { echo "run 'make venv' first" >&2; exit 1; }
	$(VPY) -m pip install --quiet -r requirements.txt
	$(VPY) scripts/lock_requirements.py requirements-lock.txt
	PYTHONWARNINGS="ignore:Editable installation" \
	  $(VPY) -m pip install --quiet --no-deps --no-build-isolation $(addprefix -e ,$(PKG_DIRS))
	@touch $(VENV_STAMP)

clean:
	rm -rf build install log out .pytest_cache .ruff_cache .hypothesis
	find . -path ./$(VENV) -prune -o \( -name __pycache__ -o -name '*.egg-info' \) -type d -print0 \
	  | xargs -0 rm -rf

distclean: clean
	rm -rf $(VENV)

# Two commands do all set-up on a fresh Debian 12 machine (no ROS install needed):
#   make demo   - set up, then run the main job on the built-in default
#   make test   - set up, then run the whole test suite
# Both are idempotent: the venv is rebuilt only when constraints.txt/requirements.txt/setup.py change.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
SYSTEM_STAMP := $(VENV)/.system
ASSETS_STAMP := .cache/assets/.ready
INTERFACES_STAMP := $(VENV)/.interfaces
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: setup test demo clean-venv lint bench

setup: $(STAMP) $(INTERFACES_STAMP) $(ASSETS_STAMP)

$(SYSTEM_STAMP): scripts/setup_system.sh
	@bash scripts/setup_system.sh
	@mkdir -p $(VENV) && touch $@

$(STAMP): $(SYSTEM_STAMP) constraints.txt requirements.txt $(wildcard requirements/*.txt) setup.py package.xml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -c constraints.txt -r requirements.txt
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
	@touch $@

# tf2_msgs and vision_msgs, which the PyPI ROS wheels lack, built from scripts/interfaces/
$(INTERFACES_STAMP): $(STAMP) scripts/build_interfaces.sh $(wildcard scripts/interfaces/*/* scripts/interfaces/*/msg/*)
	@bash scripts/build_interfaces.sh $(VENV)
	@touch $@

# furniture models converted for MuJoCo (cached; rebuilt when missing or when their config changes)
$(ASSETS_STAMP): $(STAMP) config/sim_models.yaml semantic_vtr/sim/assets.py
	$(BIN)/semantic-vtr sim assets
	@touch $@

test: $(STAMP) $(INTERFACES_STAMP) $(ASSETS_STAMP)
	$(BIN)/python -m pytest

demo: $(STAMP) $(INTERFACES_STAMP) $(ASSETS_STAMP)
	$(BIN)/semantic-vtr demo

bench: $(STAMP) $(INTERFACES_STAMP) $(ASSETS_STAMP)
	$(BIN)/semantic-vtr bench all --json

lint: $(STAMP)
	$(BIN)/python -m flake8 semantic_vtr test || true

clean-venv:
	rm -rf $(VENV)

# The README's two commands: `make demo` and `make test`. Both set up .venv first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

# The ROS 2 wheels find packages through the ament index in the venv; logs stay in runs/.
export AMENT_PREFIX_PATH := $(abspath $(VENV))$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))
export ROS_LOG_DIR ?= $(abspath runs/ros_log)
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: venv demo test bench clean

venv: $(STAMP)

$(STAMP): setup.py setup.cfg package.xml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[ros,test]'
	touch $(STAMP)

demo: venv
	$(BIN)/jerk-planner paper --out runs/paper
	$(BIN)/jerk-planner demo --out runs/demo
	$(BIN)/jerk-planner experiment --out runs/experiment

test: venv
	$(BIN)/python -m pytest -q

bench: venv
	$(BIN)/python -m pip install --quiet -e '.[ros,test,bench]'
	$(BIN)/python -m jerk_planner.bench

clean:
	rm -rf $(VENV) build install log *.egg-info

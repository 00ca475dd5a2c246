# The README's two commands: `make demo` and `make test`. Both bootstrap on their own.
SHELL := /bin/bash
ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))
# Source the venv and the workspace overlay for each recipe that runs ROS code.
ENV := source $(ROOT)/.venv/bin/activate && source $(ROOT)/ros2_ws/install/setup.bash &&

.PHONY: setup demo test bench study year clean help

help:
	@echo "make setup  - create .venv (pinned), the ros2 launcher if needed, colcon build ros2_ws"
	@echo "make demo   - set up, then run the product's main job (see README)"
	@echo "make test   - set up, then run the whole test suite (pytest over tests/)"
	@echo "make bench  - set up, then print the benchmarks as JSON"
	@echo "make study  - set up, then run the paper's parametric study into study_out/"
	@echo "make year   - set up, then a simulated year of monitoring under the weather into year_out/ (YEARS=20: the trials table)"
	@echo "make clean  - remove build products (keeps .venv)"

setup:
	@bash $(ROOT)/scripts/bootstrap.sh

demo: setup
	@$(ENV) python $(ROOT)/scripts/demo.py $(DEMO_ARGS)

test: setup
	@$(ENV) python -m pytest $(ROOT)/tests $(PYTEST_ARGS)

bench: setup
	@$(ENV) bash $(ROOT)/scripts/bench.sh

study: setup
	@$(ENV) ros2 run cp_sim study --out $(ROOT)/study_out

year: setup
	@$(ENV) ros2 run cp_sim year --out $(ROOT)/year_out --years $(or $(YEARS),1)

clean:
	rm -rf $(ROOT)/ros2_ws/build $(ROOT)/ros2_ws/install $(ROOT)/ros2_ws/log $(ROOT)/ros2_ws/log-build.txt

# nonplanar-safety: the two commands a new user needs are `make demo` and `make test`.
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
ROOT := $(abspath .)
OVERLAY := source $(ROOT)/ros2_ws/install/setup.bash
# Tests and demos stay on loopback, on a domain of their own unless the caller picks one.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
ifndef ROS_DOMAIN_ID
ROS_DOMAIN_ID := $(shell echo $$(( ($$$$ % 90) + 5 )))
endif
export ROS_DOMAIN_ID
# Large road patches need 16 MiB shared-memory segments (see the profile's comment).
export FASTRTPS_DEFAULT_PROFILES_FILE ?= $(ROOT)/ros2_ws/src/nonplanar_msgs_py/config/fastdds_localhost.xml

.PHONY: setup test lint pytest demo bench clean

setup:
	@bash tools/setup.sh

lint: setup
	@$(OVERLAY) && ruff check . && ruff format --check .

pytest: setup
	@$(OVERLAY) && python -m pytest tests

test: lint pytest

# The core, contract and in-process node tests without the slow ones: under a minute on 2 cores
# (markers: see tests/conftest.py).
FAST_TESTS := tests/core tests/contract tests/nodes
FAST_MARKERS := not multiprocess and not slow and not fuzz
.PHONY: test-fast test-loaded
test-fast: setup
	@$(OVERLAY) && python -m pytest $(FAST_TESTS) -m "$(FAST_MARKERS)"

# The whole suite (make pytest's command) with one busy process per core beside it.
test-loaded: setup
	@$(OVERLAY) && bash tools/loaded_test.sh

demo: setup
	@$(OVERLAY) && nonplanar-demo --out out/demo

# The fuzz suite for FUZZ_BUDGET_S seconds (default 20 minutes) of random examples; `make test` runs a few.
.PHONY: fuzz
fuzz: setup
	@$(OVERLAY) && HYPOTHESIS_PROFILE=fuzz python -m pytest tests/fuzz -m fuzz

# docs/parameters.md and the generated tables of docs/integration.md, from the nodes' declarations.
.PHONY: docs
docs: setup
	@$(OVERLAY) && python tools/gen_param_docs.py

bench: setup
	@$(OVERLAY) && mkdir -p out/bench && python bench/run_all.py

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log out

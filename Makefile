# hmp_ros developer entry points. Everything runs in .venv/ (scripts/setup_venv.sh).
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c

VENV := .venv
PY := $(VENV)/bin/python
PYTEST_ARGS ?= -q

.PHONY: venv test demo clean

venv:
	bash scripts/setup_venv.sh

# Tests talk ROS on this machine only, in a domain of their own derived from
# the shell's PID (1..100: inside ROS's documented safe range on Linux and
# never the default 0), so parallel runs and live ROS graphs stay apart.
test: venv
	domain=$$(( $$$$ % 100 + 1 )); \
	echo "make test: ROS_DOMAIN_ID=$$domain, discovery LOCALHOST, rmw_fastrtps_cpp"; \
	env -u ROS_STATIC_PEERS -u ROS_LOCALHOST_ONLY \
	    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
	    ROS_DOMAIN_ID=$$domain HMP_TEST_ROS_DOMAIN_ID=$$domain \
	    RMW_IMPLEMENTATION=rmw_fastrtps_cpp \
	    $(PY) -m pytest $(PYTEST_ARGS) test

# The main job: a shipped test-split walk replayed through both nodes with a
# simulated robot in the loop, then the closed-loop crossing on every shipped
# walk (scripts/demo.py). ROS traffic stays on this machine.
demo: venv
	domain=$$(( $$$$ % 100 + 1 )); \
	env -u ROS_STATIC_PEERS -u ROS_LOCALHOST_ONLY \
	    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=$$domain \
	    RMW_IMPLEMENTATION=rmw_fastrtps_cpp \
	    $(PY) scripts/demo.py --out out/demo

clean:
	rm -rf $(VENV) build install log out .pytest_cache *.egg-info
	find . -path ./.git -prune -o -type d -name __pycache__ -prune -exec rm -rf {} +

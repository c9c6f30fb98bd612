# gtmbmf_ros developer entry points.
#
#   make venv        create $(VENV) (python3.11), install the package editable with the
#                    versions in constraints.txt, and make $(VENV) an ament prefix
#                    (`source $(VENV)/setup.bash` or activating it: ros2 run / ros2 launch)
#   make bench-venv  the same plus the benchmarks' extra (.[bench]: stable-baselines3)
#   make test        run the test suite inside a loopback-only network namespace, on
#                    two pytest-xdist workers (TEST_JOBS=N for another count, 0: one process)
#   make run         start the node graph (plain-Python launcher)
#   make train       train on the pendulum without ROS (core trainer)
#   make bench       run the benchmark scripts
#   make lock        rewrite constraints.txt from the current venv (after a tested upgrade)
#   make clean       remove build / cache outputs (keeps the venv; `make distclean` removes it)
#
# What is installed: setup.py (install_requires and the extras); which versions:
# constraints.txt, applied to every pip call (-c). The box2d extra (LunarLanderContinuous)
# installs from wheels on x86_64 Linux with CPython 3.10-3.13; where Box2D has no wheel (e.g.
# aarch64) it is built from source (SWIG and a C++ compiler), or leave it out:
#   make venv EXTRAS=ros-wheels,bags,test
# Two ways to get rclpy:
#   * ROS_DISTRO unset (default): ROS 2 Jazzy comes from pip wheels (the ros-wheels extra).
#   * ROS_DISTRO set (you sourced /opt/ros/<distro>/setup.bash): the venv is created with
#     --system-site-packages from the interpreter ROS was built for (`python3`), the ROS
#     wheels are NOT installed, so the system rclpy wins, and numpy / PyYAML are left to the
#     system (ROS's own Python modules are built against them); every other pin applies.

SHELL := /bin/bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := test

VENV ?= .venv
STAMP := $(VENV)/.installed
BENCH_STAMP := $(VENV)/.installed-bench
CONSTRAINTS := constraints.txt

# torch is installed first and explicitly: a loose `torch` requirement pulls the CUDA build.
# 2.13.0 is the CPU wheel available locally; override TORCH_PIP_ARGS for another index, e.g.
#   make venv TORCH_PIP_ARGS='--index-url https://download.pytorch.org/whl/cpu'
TORCH_SPEC ?= torch==2.13.0
TORCH_PIP_ARGS ?=

ifdef ROS_DISTRO
# must match the interpreter the sourced ROS 2 was built with (Jazzy on Ubuntu 24.04: 3.12)
PYTHON ?= python3
VENV_FLAGS := --system-site-packages
EXTRAS := bags,box2d,test
# the system's numpy / PyYAML stay (a venv copy would shadow what ROS was built against)
PIN := $(VENV)/constraints-ros.txt
else
PYTHON ?= python3.11
VENV_FLAGS :=
EXTRAS := ros-wheels,bags,box2d,test
PIN := $(CONSTRAINTS)
endif

PY := $(VENV)/bin/python
PIP := $(PY) -m pip

export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: venv bench-venv ament-prefix test run train bench lock clean distclean

venv: $(STAMP) ament-prefix

# always run (a few ms): links new / removed data files and executables, fixes a stale layout
ament-prefix: $(STAMP)
	$(PY) tools/ament_prefix.py $(VENV)

bench-venv: $(BENCH_STAMP) ament-prefix

$(STAMP): setup.py setup.cfg package.xml $(CONSTRAINTS)
	@command -v $(PYTHON) >/dev/null 2>&1 || { \
	  echo "make venv: ERROR: '$(PYTHON)' not found (set PYTHON=/path/to/python3.11)" >&2; exit 1; }
	@$(PYTHON) -c 'import sys, venv, ensurepip' 2>/dev/null || { \
	  echo "make venv: ERROR: '$(PYTHON)' lacks the venv/ensurepip modules (Debian/Ubuntu: apt install python3-venv)" >&2; exit 1; }
	@if [ -n "$${ROS_DISTRO:-}" ]; then \
	  echo "make venv: ROS_DISTRO=$$ROS_DISTRO is set: using the sourced ROS 2 (system rclpy, --system-site-packages, no ROS wheels)"; \
	  $(PYTHON) -c 'import rclpy' 2>/dev/null || { \
	    echo "make venv: ERROR: ROS_DISTRO is set but '$(PYTHON)' cannot import rclpy; source /opt/ros/$$ROS_DISTRO/setup.bash or set PYTHON to ROS's interpreter" >&2; exit 1; }; \
	fi
	@# a half-built venv from an interrupted run is not reused
	rm -f $(STAMP)
	$(PYTHON) -m venv $(VENV_FLAGS) $(VENV) || { \
	  echo "make venv: ERROR: '$(PYTHON) -m venv $(VENV)' failed" >&2; exit 1; }
	@if [ -n "$${ROS_DISTRO:-}" ]; then \
	  grep -viE '^(numpy|pyyaml)==' $(CONSTRAINTS) > $(PIN); fi
	$(PIP) install -c $(PIN) --upgrade pip setuptools wheel || { \
	  echo "make venv: ERROR: could not install the pinned pip/setuptools/wheel in $(VENV)" >&2; exit 1; }
	$(PIP) install -c $(PIN) $(TORCH_PIP_ARGS) '$(TORCH_SPEC)' || { \
	  echo "make venv: ERROR: could not install $(TORCH_SPEC) (CPU build expected; see TORCH_PIP_ARGS)" >&2; exit 1; }
	$(PIP) install -c $(PIN) -e '.[$(EXTRAS)]' || { \
	  echo "make venv: ERROR: installing -e .[$(EXTRAS)] with -c $(PIN) failed" >&2; exit 1; }
	$(PY) -c 'import torch, gymnasium, mujoco, rclpy, gtmbmf_ros; print("venv ok: torch", torch.__version__, "| gymnasium", gymnasium.__version__, "| mujoco", mujoco.__version__, "| rclpy from", rclpy.__file__)' || { \
	  echo "make venv: ERROR: the new venv cannot import torch/gymnasium/mujoco/rclpy/gtmbmf_ros" >&2; exit 1; }
	@if [[ ",$(EXTRAS)," == *,box2d,* ]]; then \
	  $(PY) -c 'import Box2D, gymnasium as g; g.make("LunarLanderContinuous-v3").close(); print("venv ok: Box2D", Box2D.__version__, "| LunarLanderContinuous-v3")' || { \
	    echo "make venv: ERROR: the box2d extra is installed but LunarLanderContinuous-v3 cannot be made" >&2; exit 1; }; \
	else echo "make venv: EXTRAS=$(EXTRAS) has no box2d: no LunarLanderContinuous"; fi
	touch $(STAMP)

# torch is already installed, and the constraints keep it at 2.13.0: pip never swaps it for a
# CUDA build here (stable-baselines3 asks only for torch>=2.3)
$(BENCH_STAMP): $(STAMP)
	$(PIP) install -c $(PIN) -e '.[$(EXTRAS),bench]' || { \
	  echo "make bench-venv: ERROR: installing -e .[$(EXTRAS),bench] with -c $(PIN) failed" >&2; exit 1; }
	$(PY) -c 'import torch, stable_baselines3; print("bench venv ok: torch", torch.__version__, "| stable-baselines3", stable_baselines3.__version__)'
	touch $@

# pytest-xdist workers (0: one process, no xdist). Each ROS test claims its own domain id and
# run directory, so workers never share a graph; on 2 cores 2 workers take about two thirds
# of the serial time (docs/results.md, "The test suite's time"). More workers than cores
# slow the real-time and restart tests, which wait on wall-clock deadlines.
TEST_JOBS ?= 2

test: venv
	tools/in_netns.sh $(PY) -m pytest -q -n $(TEST_JOBS) tests

# the main job: the launcher's default params file (gtmbmf_ros/launch.py MAIN_PARAMS_FILE),
# the pendulum config that holds -200; make train runs the same file in-process
run: venv
	$(PY) -m gtmbmf_ros.launch

train: venv
	$(PY) -m gtmbmf_ros.core.trainer --config config/pendulum_sac.yaml

# the exact versions of everything in the venv; run it in a bench-venv so the bench extra is
# pinned too. torch keeps no local build label (+cpu): TORCH_PIP_ARGS may pick another build.
lock: $(BENCH_STAMP)
	@if [ -n "$${ROS_DISTRO:-}" ]; then \
	  echo "make lock: ERROR: unset ROS_DISTRO: a --system-site-packages venv would lock the system's packages" >&2; exit 1; fi
	{ echo "# The tested environment: exact versions of every runtime, test and bench dependency,"; \
	  echo "# applied with -c by every pip call of 'make venv' / 'make bench-venv'."; \
	  echo "# Regenerate with 'make lock' after upgrading and running 'make test'."; \
	  $(PIP) freeze --all --exclude-editable | sed -E 's/^(torch==[^+]*)\+.*/\1/'; } > $(CONSTRAINTS).tmp
	mv $(CONSTRAINTS).tmp $(CONSTRAINTS)

bench: bench-venv
	$(PY) bench/core_bench.py
	$(PY) bench/ros_loop.py
	tools/in_netns.sh $(PY) bench/record_overhead.py
	tools/in_netns.sh $(PY) bench/scale_out.py

clean:
	rm -rf build install log .pytest_cache *.egg-info
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)

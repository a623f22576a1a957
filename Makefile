# The workspace's two commands: `make test` and `make demo` (see README.md).
# Everything runs through tools/ros_env: DDS on loopback (the localhost profile, SYSTEM_DEFAULT
# discovery range), a private domain id, a temporary ROS_HOME.
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := test

PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed-$(shell sha256sum env/requirements.lock | cut -c1-16)
RUN := tools/ros_env
COLCON_FLAGS := --base-paths src --event-handlers console_cohesion- summary+
# Benchmarks run briefly inside `make test` (their tables still print); `make bench` runs them fully.
PYTEST_FLAGS ?= -W ignore::DeprecationWarning --benchmark-max-time=0.2 --benchmark-min-rounds=3 \
  --benchmark-columns=min,median,mean,max,rounds --benchmark-sort=name

.PHONY: test demo sim bags warm-bags build unit graph-tests env lock clean bench bench-calib

# Environment: rebuilt only when the lock file changes (the stamp carries the lock's hash).
env: $(STAMP)
$(STAMP): env/requirements.lock
	@$(PYTHON) -c 'import ensurepip, venv' 2>/dev/null || { echo "error: $(PYTHON) cannot create virtual environments; on Debian: sudo apt install python3-venv"; exit 1; }
	@echo "== creating the Python environment in $(VENV) from env/requirements.lock"
	@rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --disable-pip-version-check -q --require-hashes --no-deps -r env/requirements.lock
	@touch $@

# Regenerate the hashed lock from env/requirements.in (needs network to the package index).
lock:
	$(PYTHON) -m venv .cache/lock-venv && .cache/lock-venv/bin/pip install -q uv
	.cache/lock-venv/bin/uv pip compile --python-version 3.11 --python-platform x86_64-manylinux_2_28 \
	  --generate-hashes --no-emit-index-url --no-emit-find-links --no-header \
	  env/requirements.in -o env/requirements.lock

# flock: several shells building one workspace at once would corrupt build/ and install/.
build: env
	flock .colcon.lock $(RUN) colcon build $(COLCON_FLAGS)

# The long simulator bags the tests use, rendered once per generator version, two at a time.
warm-bags: build
	$(RUN) install/omni_sim/lib/omni_sim/generate_bags --warm-cache --jobs 2 --no-progress

unit: build warm-bags
	$(RUN) colcon test $(COLCON_FLAGS) --executor sequential --return-code-on-test-failure \
	  --pytest-args -q -p no:cacheprovider $(PYTEST_FLAGS)
	$(RUN) colcon test-result --all --verbose

graph-tests: build
	$(RUN) python -m pytest test -q -p no:cacheprovider $(PYTEST_FLAGS)

test: unit graph-tests

# Calibrate the lens from the committed calibration bag, then localize experiments 1 and 2 with
# that calibration through the live graph, next to the paper's Tables 1-2.
DEMO_OUT ?= demo_results
demo: build warm-bags
	mkdir -p $(DEMO_OUT)
	$(RUN) install/omni_calib/lib/omni_calib/calibrate --bag bags/calibration --force --no-progress \
	  --out $(DEMO_OUT)/lens.yaml --json $(DEMO_OUT)/calibration.json --plots $(DEMO_OUT)/calibration
	$(RUN) install/omni_lab/lib/omni_lab/demo --out $(DEMO_OUT) --calibration $(DEMO_OUT)/lens.yaml

# Closed loop: camera simulator, firmware simulator, base driver and the whole graph drive a rectangle.
SIM_OUT ?= sim_results
sim: build
	$(RUN) install/omni_lab/lib/omni_lab/closed_loop --obstacle --output-dir $(SIM_OUT)

# Re-render the committed bags and compare their content with bags/ (omni_sim.bag_fingerprint).
bags: build
	$(RUN) install/omni_sim/lib/omni_sim/generate_bags --check --out bags

bench: build
	$(RUN) python -m pytest src test -q -p no:cacheprovider -W ignore::DeprecationWarning \
	  -k bench --benchmark-only --benchmark-columns=min,median,mean,max,rounds

# Checkerboard calibration, ours vs cv2.fisheye.calibrate on the hard rendered sets (minutes).
bench-calib: build
	mkdir -p bench_results
	$(RUN) install/omni_lab/lib/omni_lab/bench_calibration --json bench_results/calibration.json

clean:
	rm -rf build install log

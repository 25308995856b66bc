# The README's two commands are `make demo` and `make test`; both set up what is missing first.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.tapnet-setup
PACKAGES := src/tapnet_perception src/tapnet_policy src/tapnet_motion src/tapnet_sim
APT_PACKAGES := iproute2 libusb-1.0-0 cmake g++
INTERFACES := $(wildcard msg/CMakeLists.txt msg/package.xml msg/*/*.msg msg/*/*.srv msg/*/*.action)
# DDS stays on this machine in every process started from here (see shared notes: loopback only).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export PYTHONHASHSEED := 0

.PHONY: setup test demo demo-arm demo-truth bench-demo cell-bench soak speed-bench clean

setup: $(STAMP)

$(STAMP): requirements.txt requirements-ros.txt tools/ros_setup.py $(INTERFACES) Makefile \
          $(foreach p,$(PACKAGES),$(p)/setup.py)
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then echo "apt: installing$$missing"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; fi
	@[ -x $(PY) ] || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install -q --disable-pip-version-check -r requirements-ros.txt
	$(PY) tools/ros_setup.py
	$(PY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation $(foreach p,$(PACKAGES),-e $(p))
	@touch $(STAMP)

test: setup
	$(PY) -m pytest -q test

# The demo targets own their output folder: each run starts it afresh.
demo: setup
	rm -rf out/demo
	$(VENV)/bin/tapnet-cell --episodes 1 --seed 0 --boxes 20 --target multi-last --policy tapnet++-search@2h3 \
	  --perception rgbd --motion teleport --out out/demo

demo-arm: setup
	rm -rf out/demo-arm
	$(VENV)/bin/tapnet-cell --episodes 1 --seed 0 --boxes 20 --target multi-last --policy tapnet++ \
	  --perception rgbd --motion plan --out out/demo-arm

demo-truth: setup
	rm -rf out/demo-truth
	$(VENV)/bin/tapnet-cell --episodes 1 --seed 0 --boxes 20 --target multi-last --policy tapnet++ \
	  --perception truth --motion teleport --out out/demo-truth

bench-demo: setup
	$(VENV)/bin/tapnet-bench --generate rand --count 20 --boxes 20 --seed 0 --target single \
	  --policy greedy-ems --out out/bench-demo/results.json --render out/bench-demo

cell-bench: setup
	rm -rf out/cell-bench
	$(VENV)/bin/tapnet-cell-bench --episodes 20 --seed 0 --boxes 20 --target multi-last \
	  --policies tapnet++ tapnet++-search@2h3 greedy-ems --perception rgbd --motion teleport --out out/cell-bench

soak: setup
	rm -rf out/soak
	$(VENV)/bin/tapnet-cell --soak 50 --boxes 6 --perception truth --motion teleport --no-bag-images \
	  --out out/soak

speed-bench: setup
	$(VENV)/bin/tapnet-speed-bench --seed 0 --out out/speed.json

clean:
	rm -rf $(VENV) out .pytest_cache

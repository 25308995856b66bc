#!/usr/bin/env bash
# Run the test suite on Python 3.12 (Jazzy's own Python), without ROS.
#
#   tools/py312_check.sh PYTHON3.12 [VENV]      (VENV defaults to .venv312; needs root for apt)
#
# The ros-jazzy-* wheels are cp311 only, so here the tests that need ROS skip, saying so. What 3.12 needs
# beyond requirements.txt:
# pybullet 3.2.7 has no cp312 wheel and builds from source (g++); torch 2.13.0 comes from PyPI, whose Linux
# wheel is the CUDA build (the CPU wheel of these machines is cp311), and its triton, which a CPU run never
# uses, is removed: imported by torch.optim beside our other native modules it crashed the interpreter
# (segmentation fault); ur_analytic_ik builds from source and would clone Eigen over the network, so it is
# pointed at Debian's libeigen3-dev instead.
set -euo pipefail
py312=${1:?usage: tools/py312_check.sh PYTHON3.12 [VENV]}
venv=${2:-.venv312}
cd "$(dirname "$0")/.."
"$py312" -c 'import sys; assert sys.version_info[:2] == (3, 12), sys.version'
missing=""
for p in libeigen3-dev g++; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
if [ -n "$missing" ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $missing; fi
[ -x "$venv/bin/python" ] || "$py312" -m venv "$venv"
py="$venv/bin/python"
"$py" -m pip install -q -r <(grep -v '^ur_analytic_ik==' requirements.txt)
"$py" -m pip uninstall -y -q triton 2>/dev/null || true
"$py" -m pip install -q "$(grep '^ur_analytic_ik==' requirements.txt)" \
  --config-settings=cmake.define.EIGEN_ROOT=/usr/include/eigen3
"$py" -m pip install -q --no-deps --no-build-isolation \
  -e src/tapnet_perception -e src/tapnet_policy -e src/tapnet_motion -e src/tapnet_sim
PYTHONHASHSEED=0 "$py" -m pytest -q -rs -p no:cacheprovider test

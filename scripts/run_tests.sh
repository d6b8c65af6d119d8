#!/usr/bin/env bash
# README command 2: set up (.venv, dependencies, interface package) and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# -P: the tests import the installed package (training/ installs as thermal_piml_ros.training),
# not the checkout that is the current directory.
exec .venv/bin/python -P -m pytest -ra -q "$@"

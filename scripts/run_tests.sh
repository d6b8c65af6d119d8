#!/usr/bin/env bash
# README command 2: set up (.venv, dependencies, interface package) and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
exec .venv/bin/python -m pytest -ra -q "$@"

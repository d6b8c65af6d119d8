#!/usr/bin/env bash
# README command 1: set up from scratch and run the main job on the shipped defaults.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec bash scripts/main_job.sh "$@"

#!/usr/bin/env bash
# README command 1 (after `bash scripts/setup.sh`): the ROS 2 face of thermal_piml_ros.
#
# Starts the thermal_estimator node on the shipped defaults
# (config/thermal_estimator.yaml), runs a planner client (service calls for a
# few cases and models, and a one-orbit forecast with an instrument schedule that
# prints the first predicted limit crossing) and a health monitor (/diagnostics and the estimate)
# as separate processes that print what they got, then stops the node with
# SIGINT and checks that it exits with status 0.
# DDS stays on this machine: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a
# ROS_DOMAIN_ID of its own (override with ROS_DOMAIN_ID=N).
# Exit status 0 when the node, the planner and the monitor all succeeded.
set -uo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
PY=${PYTHON:-$ROOT/.venv/bin/python}
PARAMS=${PARAMS:-config/thermal_estimator.yaml}
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-$(( $$ % 100 + 1 ))}
unset ROS_LOCALHOST_ONLY
export PYTHONPATH=$ROOT${PYTHONPATH:+:$PYTHONPATH}
export PYTHONUNBUFFERED=1
WORK=$(mktemp -d "${TMPDIR:-/tmp}/thermal_main_job.XXXXXX")
NODE_LOG=$WORK/thermal_estimator.log
NODE_PID=
MON_PID=

say() { echo "[main_job] $*"; }

stop_node() {    # SIGINT, then wait up to 10 s; sets NODE_RC
  NODE_RC=
  [ -n "$NODE_PID" ] || return 0
  if kill -0 "$NODE_PID" 2>/dev/null; then
    local t0; t0=$(date +%s.%N)
    kill -INT "$NODE_PID"
    for _ in $(seq 100); do kill -0 "$NODE_PID" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$NODE_PID" 2>/dev/null; then
      say "node did not stop within 10 s of SIGINT; killing it"
      kill -KILL "$NODE_PID" 2>/dev/null
    fi
    wait "$NODE_PID"; NODE_RC=$?
    say "node stopped by SIGINT: exit status $NODE_RC after $(awk "BEGIN {printf \"%.2f\", $(date +%s.%N) - $t0}") s"
  else
    wait "$NODE_PID"; NODE_RC=$?
  fi
  NODE_PID=
}

cleanup() {
  [ -n "$MON_PID" ] && kill "$MON_PID" 2>/dev/null
  stop_node
}
trap cleanup EXIT
trap 'exit 130' INT TERM

say "ROS_DOMAIN_ID=$ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE"
say "starting thermal_estimator --params-file $PARAMS (log: $NODE_LOG)"
"$PY" -m thermal_piml_ros.node.estimator_node --ros-args --params-file "$PARAMS" \
  > "$NODE_LOG" 2>&1 &
NODE_PID=$!

# Ready when the node logs "ready" (models built and warmed up, service up).
for _ in $(seq 1800); do
  grep -q ']: ready in' "$NODE_LOG" 2>/dev/null && break
  kill -0 "$NODE_PID" 2>/dev/null || break
  sleep 0.1
done
if ! grep -q ']: ready in' "$NODE_LOG" 2>/dev/null; then
  say "the node did not become ready:"
  cat "$NODE_LOG"
  exit 1
fi
sed 's/^/[node] /' "$NODE_LOG"

say "health_monitor (separate process, in the background while the planner runs)"
"$PY" -m thermal_piml_ros.node.health_monitor --duration 6 > "$WORK/health_monitor.out" 2>&1 &
MON_PID=$!

say "planner_client (separate process)"
"$PY" -m thermal_piml_ros.node.planner_client --models piml-a,hf,lf,persistence \
  --forecast-model piml-a
PLANNER_RC=$?

wait "$MON_PID"; MON_RC=$?; MON_PID=
say "health_monitor output:"
sed 's/^/[health_monitor] /' "$WORK/health_monitor.out"

stop_node
trap - EXIT
say "node log after start-up:"
sed '1,/]: ready in/d; s/^/[node] /' "$NODE_LOG"
say "planner_client exit $PLANNER_RC, health_monitor exit $MON_RC, node exit $NODE_RC"
if [ "$PLANNER_RC" = 0 ] && [ "$MON_RC" = 0 ] && [ "$NODE_RC" = 0 ]; then
  say "OK"
  rm -rf "$WORK"
  exit 0
fi
say "FAILED (logs kept in $WORK)"
exit 1

#!/usr/bin/env bash
# Produce the shipped checkpoints and their report with ONE command:
#
#     bash training/ship_models.sh            # full data set (data/dataset.npz), default preset
#     PRESET=quick bash training/ship_models.sh   # quick data set, quick preset (minutes)
#
# Writes models/piml_a.pt (python source), models/piml_as.pt (synthetic TD-format dataset),
# models/ann_python.pt, models/ann_td.pt, the cross-source companions models/piml_a_td.pt and
# models/piml_as_python.pt (so every row of the report is a model trained on that source),
# and models/report/ (report.md, metrics.json, PNG figures). The data set is built first when it is missing
# (thermal-piml generate / reference / dataset). Every step is seeded (SEED, default 0).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
PRESET=${PRESET:-default}
SEED=${SEED:-0}
OUT=${OUT:-models}
QUICK=()
if [ "$PRESET" = quick ]; then QUICK=(--quick); fi
DATA=()
if [ -n "${DATASET:-}" ]; then DATA=(--dataset "$DATASET"); fi
cli() { "$PY" -m thermal_piml_ros.cli "$@"; }

mkdir -p "$OUT"
cli train --model piml-a --source python --preset "$PRESET" --seed "$SEED" "${DATA[@]}" \
    --out "$OUT/piml_a.pt"
cli train --model piml-a --source td --preset "$PRESET" --seed "$SEED" "${DATA[@]}" \
    --out "$OUT/piml_a_td.pt"
cli train --model piml-as --source td --preset "$PRESET" --seed "$SEED" "${DATA[@]}" \
    --out "$OUT/piml_as.pt"
cli train --model piml-as --source python --preset "$PRESET" --seed "$SEED" "${DATA[@]}" \
    --out "$OUT/piml_as_python.pt"
cli train --model ann --source python --preset "$PRESET" --seed "$SEED" "${DATA[@]}" \
    --out "$OUT/ann_python.pt"
cli train --model ann --source td --preset "$PRESET" --seed "$SEED" "${DATA[@]}" \
    --out "$OUT/ann_td.pt"
for src in python td; do     # reference rows beyond the paper: the ANN predicting T - T0
  cli train --model ann --ann-residual --source "$src" --preset "$PRESET" --seed "$SEED" \
      "${DATA[@]}" --out "$OUT/ann_residual_$src.pt"
done
cli bounds "${QUICK[@]}" "${DATA[@]}" --models-dir "$OUT"    # error_bounds.json (split conformal)
cli evaluate "${QUICK[@]}" "${DATA[@]}" --models-dir "$OUT" --report "$OUT/report"
chmod 644 "$OUT"/*.pt "$OUT"/error_bounds.json "$OUT"/report/*     # atomic writes create 0600 files

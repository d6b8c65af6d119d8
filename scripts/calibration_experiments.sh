#!/bin/bash
# The calibration experiments of docs/calibration.md and the README's "Calibration" section.
# Usage: bash scripts/calibration_experiments.sh [WORKDIR]   (default build/cal; run from the
# repository root with the package's venv; THERMAL_PIML_CACHE as usual)
set -euo pipefail
W=${1:-build/cal}
mkdir -p "$W"
PY=${PYTHON:-.venv/bin/python}
CLI="$PY -m thermal_piml_ros.cli"
# start: the default spacecraft + a contact under the protrusion; truth: perturbed copy
"$PY" - "$W" <<'PYEOF'
import pathlib, sys
import yaml
w = pathlib.Path(sys.argv[1])
base = pathlib.Path('config/spacecraft.yaml').read_text()
contact = ('conductors:\n  - {name: bench_foot, type: contact, surfaces: [optical_bench, '
           'protrusion], conductance: 10.0}\n')
(w / 'start.yaml').write_text(base + contact)
d = yaml.safe_load(base + contact)
d['materials']['main']['emissivity'] = round(0.82 * 1.15, 6)            # +15 %
d['materials']['main']['thickness'] = 0.008                             # -20 %
d['materials']['optical_bench']['emissivity'] = round(0.92 * 0.85, 6)   # -15 %
d['conductors'][0]['conductance'] = 15.0                                # +50 %
(w / 'truth.yaml').write_text('# recovery experiment: the perturbed file\n' + yaml.safe_dump(
    d, sort_keys=False, default_flow_style=None, width=99))
PYEOF
FREE='materials.main.emissivity,materials.main.thickness,materials.optical_bench.emissivity,conductors.bench_foot'
T() { /usr/bin/time -f "wall %e s" "$@"; }
T $CLI reference --spacecraft "$W/truth.yaml" --orbits 12 --beta-max 60 --out "$W/td_truth" \
  --workers 1 > "$W/ref.log" 2>&1
T $CLI calibrate --spacecraft "$W/start.yaml" --td "$W/td_truth" --free "$FREE" \
  --max-samples 300 --out "$W/calibrated.yaml" --json "$W/recovery.json" > "$W/recovery.log" 2>&1
T $CLI calibrate --spacecraft "$W/truth.yaml" --td "$W/td_truth" --free "$FREE" \
  --max-samples 300 --max-iterations 1 --json "$W/floor.json" > "$W/floor.log" 2>&1
T $CLI calibrate --spacecraft "$W/start.yaml" --td "$W/td_truth" --free "$FREE" \
  --max-samples 300 --sensors 20 --json "$W/sparse.json" > "$W/sparse.log" 2>&1
# the floor at the same 20 sensors (the truth file, one iteration: its "before" error)
T $CLI calibrate --spacecraft "$W/truth.yaml" --td "$W/td_truth" --free "$FREE" \
  --max-samples 300 --sensors 20 --max-iterations 1 --json "$W/floor_sparse.json" \
  > "$W/floor_sparse.log" 2>&1
# the same fit with the robust loss (main emissivity against the HF-reference difference)
T $CLI calibrate --spacecraft "$W/start.yaml" --td "$W/td_truth" --free "$FREE" \
  --max-samples 300 --loss soft_l1 --json "$W/recovery_soft_l1.json" > "$W/recovery_soft_l1.log" 2>&1
T $CLI calibrate --spacecraft "$W/start.yaml" --td "$W/td_truth" --free "$FREE" \
  --max-samples 300 --fit-samples 64 --objective both --rollout-segments 6 \
  --json "$W/recovery_both.json" > "$W/recovery_both.log" 2>&1
# the default spacecraft against the existing synthetic TD-format dataset
TD=${TD:-data/td}
T $CLI calibrate --td "$TD" --max-samples 200 --loss soft_l1 \
  --free 'materials.*.emissivity,materials.main.thickness,materials.main.conductivity,materials.optical_bench.conductivity' \
  --out "$W/default_calibrated.yaml" --json "$W/default.json" > "$W/default.log" 2>&1
# runtime: the recovery case with 20 free parameters on 1,000 fitting + 1,000 held-out
# samples (20 orbits of reference data from the truth file); the optimizer sees all 1,000
# fitting samples (cost and gradient), each Jacobian 63 of them (--jacobian-samples 64)
T $CLI reference --spacecraft "$W/truth.yaml" --orbits 20 --beta-max 60 --out "$W/td_truth20" \
  --workers 1 > "$W/ref20.log" 2>&1
FREE20='materials.*.emissivity,materials.*.conductivity,materials.optical_bench.specific_heat,materials.protrusion.specific_heat,materials.gimbal.specific_heat,materials.solar_array.specific_heat,materials.main.thickness,conductors.bench_foot,dissipation.optical_bench,dissipation.protrusion,dissipation.main_1,dissipation.gimbal_1'
T $CLI calibrate --spacecraft "$W/start.yaml" --td "$W/td_truth20" --free "$FREE20" \
  --max-samples 1000 --json "$W/p20.json" > "$W/p20.log" 2>&1
# its floor: the truth file against the same 940 samples, one iteration
T $CLI calibrate --spacecraft "$W/truth.yaml" --td "$W/td_truth20" --free "$FREE20" \
  --max-samples 1000 --max-iterations 1 --json "$W/floor20.json" > "$W/floor20.log" 2>&1

# Copyright 2026 thermal_piml_ros developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Write the shipped example case config/cases/example_beta30.json (SPEC section 10).

Initial temperatures: the HF model's state 60 deg into an orbit at beta 30 deg,
after SPIN_UP_ORBITS orbits of spin-up from 280 K (the periodic orbit, so the state is
like the learned models' training data and their physics floor does not take it); loads:
the absorbed loads at that orbit position. Re-run after changing the default spacecraft.
"""
import json
import pathlib
import sys

import numpy as np

from thermal_piml_ros.geometry.orbit import orbit_period_s  # noqa: E402
from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft  # noqa: E402
from thermal_piml_ros.physics.embedded_model import PhysicsSolver  # noqa: E402
from thermal_piml_ros.radiation.cache import orbit_loads  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


BETA, ANGLE = 30.0, 60.0
SPIN_UP_ORBITS = 20


def main() -> int:
    sc = load_spacecraft()
    ps = PhysicsSolver(sc)
    period = orbit_period_s(sc.environment)
    seg = sc.solver.horizon
    m = int(round(period / seg))
    angles = np.arange(m) * 360.0 / m
    loads = orbit_loads(sc, BETA, angles).loads_W
    T = np.full(sc.n_dense, 280.0)
    for _ in range(SPIN_UP_ORBITS):
        T = ps.solve_orbit(T, loads, segment_s=period / m)[-1]
    k = int(round(ANGLE / 360.0 * m))
    T = ps.solve_orbit(T, loads[:k], segment_s=period / m)[-1]
    case = {'initial_temperatures_K': [round(float(t), 6) for t in T],
            'loads_W': [round(float(q), 9) for q in loads[k]],
            'horizon_s': sc.solver.horizon,
            'note': f'HF state at beta {BETA:g} deg, orbit angle {angles[k]:.1f} deg'}
    out = ROOT / 'config' / 'cases' / 'example_beta30.json'
    out.write_text(json.dumps(case, indent=1) + '\n')
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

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
A/B in one process: a full Jacobian on 1,000 samples against one refinement iteration.

Usage (repository root, THERMAL_PIML_CACHE as usual):
``PYTHONPATH=. .venv/bin/python scripts/calibration_gradient_ab.py [TD_DIR]`` (default
data/td). The 20 free parameters of the README's runtime case, at the start values.
"""
import sys
import time
import types

import numpy as np
from thermal_piml_ros.cli import calibrate_cmd as cc
from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
from thermal_piml_ros.learning import calibration as cal
from thermal_piml_ros.physics.embedded_model import default_view_factors

FREE = ('materials.*.emissivity,materials.*.specific_heat,materials.*.conductivity,'
        'materials.*.thickness')


def main(td: str) -> None:
    """Time the cost, the gradient and the Jacobians; check the gradient against J^T r."""
    sc = load_spacecraft(None)
    args = types.SimpleNamespace(dataset=None, td=td, node_map=None, td_unit=None,
                                 truth_sensors=None, sensor_table=None, bags=None,
                                 cadence=60.0)
    data = cc.read_data(args, sc)
    fit_idx, _, _ = cc.split(data, 1000)
    fit = cc.fit_data(sc, data, None).subset(fit_idx)
    params = cal.select_parameters(sc, FREE)
    obj = cal.Objective(sc, params, default_view_factors(sc), fit)
    x = np.ones(len(params))
    sub = cal.jacobian_subset(len(fit), 64)
    obj.jacobian(x, sub[:1])                      # compile
    obj.gradient(x, np.zeros(obj.n_residuals()))
    for rep in range(2):
        t = time.perf_counter()
        r = obj.residuals(x)
        t_cost = time.perf_counter() - t
        t = time.perf_counter()
        g = obj.gradient(x, r)
        t_grad = time.perf_counter() - t
        t = time.perf_counter()
        cal.gauss_newton(obj, sub, obj.jacobian(x, sub), x)
        t_sub = time.perf_counter() - t
        print(f'rep {rep}: cost on {len(fit)} {t_cost:.1f} s, gradient on {len(fit)} '
              f'{t_grad:.1f} s, Jacobian on {len(sub)} {t_sub:.1f} s', flush=True)
    t = time.perf_counter()
    J = obj.jacobian(x)
    t_full = time.perf_counter() - t
    err = np.linalg.norm(J.T @ r - g) / np.linalg.norm(g)
    print(f'full Jacobian on {len(fit)}: {t_full:.1f} s; |J^T r - g| / |g| = {err:.2e}')


if __name__ == '__main__':
    main(sys.argv[1] if len(sys.argv) > 1 else 'data/td')

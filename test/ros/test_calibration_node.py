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
Serve a calibrated spacecraft file (conductors, dissipation, fitted properties) in the node.

Every model answers on it; the physics models equal the in-process solver on that file,
the learned ones fall back (their checkpoints belong to the file they were trained on).
"""
from __future__ import annotations

import json

from helpers import default_data
from helpers import REPO_ROOT as REPO
import numpy as np
import pytest
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.timeout(240)]

MODEL_NAMES = ('piml-a', 'piml-as', 'ann', 'hf', 'lf', 'persistence')


@pytest.fixture(scope='module')
def calibrated_file(tmp_path_factory):
    """Write what ``calibrate --out`` writes: the default file with fitted values set."""
    data = default_data()
    data['materials']['main']['emissivity'] = 0.9
    data['conductors'] = [{'name': 'bench_foot', 'type': 'contact',
                           'surfaces': ['optical_bench', 'protrusion'], 'conductance': 25.0}]
    data['dissipation'] = {'optical_bench': 20.0}
    path = tmp_path_factory.mktemp('calibrated') / 'calibrated.yaml'
    path.write_text('# Calibrated by: thermal-piml calibrate (test)\n' + yaml.safe_dump(data))
    return path


def test_every_model_answers_on_the_calibrated_file(running_node, calibrated_file):
    from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
    from thermal_piml_ros.models.registry import create_model
    from thermal_piml_ros.physics.embedded_model import PhysicsSolver
    case = json.loads((REPO / 'config' / 'cases' / 'example_beta30.json').read_text())
    T0, Q = np.asarray(case['initial_temperatures_K']), np.asarray(case['loads_W'])
    sc = load_spacecraft(calibrated_file)
    physics = PhysicsSolver(sc)
    default = PhysicsSolver(load_spacecraft())
    # the shipped params file restates the default file's material values (they override
    # the spacecraft file's), so the fitted value is passed as well, as a user would
    params = {'spacecraft_file': str(calibrated_file), 'materials.main.emissivity': 0.9}
    with running_node(params) as (_, client):
        for model in MODEL_NAMES:
            res = client.call(model=model, horizon_s=50.0, initial_temperatures_k=T0.tolist(),
                              loads_w=Q.tolist())
            assert res.success, f'{model}: {res.message}'
            if model in ('piml-a', 'piml-as', 'ann'):
                assert res.model in ('hf', 'lf', 'persistence') and 'fallback' in res.message
                continue
            assert res.model == model
            ours = create_model(model, physics).predict(T0, Q, 50.0).temperatures_K
            np.testing.assert_allclose(res.temperatures_k, ours, rtol=0, atol=1e-6)
            if model != 'persistence':      # the conductor and dissipation change the answer
                before = create_model(model, default).predict(T0, Q, 50.0).temperatures_K
                assert np.max(np.abs(np.asarray(res.temperatures_k) - before)) > 0.05

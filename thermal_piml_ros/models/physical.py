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
The physical models and the ``--nodes`` parser for custom fixed nodalizations.

``hf`` (the FD solver on the dense mesh), ``lf`` (3 nodes per surface dimension) and
``persistence`` (prediction = initial temperatures).
"""
from __future__ import annotations

from thermal_piml_ros.geometry.spacecraft import Spacecraft, SpacecraftError
from thermal_piml_ros.models.base import ThermalModel
from thermal_piml_ros.physics.embedded_model import PhysicsSolver

LF_NODES = 3


class FixedNodalizationModel(ThermalModel):
    """The physics model at one fixed nodalization (HF, LF or any --nodes choice)."""

    def __init__(self, physics: PhysicsSolver, nodalization, name: str):
        super().__init__(physics)
        self.nodalization = self.sc.check_nodalization(nodalization)
        self.name = name

    def predict_batch(self, T0, Q, horizon_s=None):
        T = self.physics.solve(T0, Q, self.nodalization, horizon_s, layout='fixed')
        return T, [self.nodalization] * len(T)


class PersistenceModel(ThermalModel):
    name = 'persistence'

    def predict_batch(self, T0, Q, horizon_s=None):
        T0 = self.physics.check_dense('initial temperatures', T0, kelvin=True)
        self.physics.check_dense('loads', Q, kelvin=False)
        self.physics.n_steps(horizon_s)
        return T0.copy(), [self.sc.dense_nodalization] * len(T0)


def parse_nodes(sc: Spacecraft, text: str, base) -> tuple:
    """``--nodes`` value: 'n1,n2,...' (one per surface) or 'surface=n,...' (others from base)."""
    items = [t.strip() for t in str(text).split(',') if t.strip()]
    if not items:
        raise SpacecraftError('--nodes: empty')
    nod = list(base)
    if all('=' not in t for t in items):
        if len(items) != len(sc.surfaces):
            raise SpacecraftError(f'--nodes: expected {len(sc.surfaces)} counts (one per surface: '
                                  f'{",".join(sc.surface_names)}), got {len(items)}')
        pairs = list(zip(sc.surface_names, items))
    else:
        pairs = []
        for t in items:
            if '=' not in t:
                raise SpacecraftError(f'--nodes: {t!r} is not surface=count')
            name, value = (x.strip() for x in t.split('=', 1))
            sc.surface_index(name)
            pairs.append((name, value))
    for name, value in pairs:
        try:
            n = int(value)
        except ValueError:
            raise SpacecraftError(f'--nodes: count for surface {name!r} is not an integer: '
                                  f'{value!r}') from None
        nod[sc.surface_index(name)] = n
    return sc.check_nodalization(nod)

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
The spacecraft schema (SPEC section 3) as frozen dataclasses, and its error type.

:class:`Spacecraft` holds materials, surfaces, node limits, solver settings and the
environment, and defines the dense node ordering (SPEC section 4) once: surfaces in file
order; a 2D surface at ``n`` nodes per dimension has ``n * n`` nodes with node ``(i, j)``
(``i`` along ``u``, ``j`` along ``v``) at flat index ``i * n + j``; a 1D surface has ``n``
nodes along its axis. Files are read by :mod:`.spacecraft_parser`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property
import math
from typing import Mapping, Sequence

import numpy as np

MATERIAL_KEYS = ('emissivity', 'absorptivity', 'specific_heat', 'conductivity', 'density',
                 'thickness')


class SpacecraftError(ValueError):
    """A spacecraft file (or spacecraft-dependent input) is invalid; the message names the key."""


@dataclass(frozen=True)
class Material:
    emissivity: float       # IR emissivity, 0..1
    absorptivity: float     # solar absorptivity, 0..1
    specific_heat: float    # J/kg/K
    conductivity: float     # W/m/K
    density: float          # kg/m^3
    thickness: float        # m (shell / wall thickness)


@dataclass(frozen=True)
class Surface:
    """One surface. ``kind`` is 'rectangle' (2D) or 'cylinder' (1D)."""

    name: str
    kind: str
    material: str
    origin: tuple = (0.0, 0.0, 0.0)     # rectangle corner / cylinder base centre
    u: tuple = (0.0, 0.0, 0.0)          # rectangle edge vectors
    v: tuple = (0.0, 0.0, 0.0)
    sides: int = 1                      # rectangle: 1 radiates along u x v, 2 both sides
    axis: tuple = (0.0, 0.0, 0.0)       # cylinder axis vector (length = cylinder length)
    radius: float = 0.0                 # cylinder radius

    @property
    def is_2d(self) -> bool:
        return self.kind == 'rectangle'

    def node_count(self, n: int) -> int:
        """Return the number of nodes at ``n`` nodes per dimension (n*n for 2D, n for 1D)."""
        return n * n if self.is_2d else n

    @property
    def length_u(self) -> float:
        return float(np.linalg.norm(self.u))

    @property
    def length_v(self) -> float:
        return float(np.linalg.norm(self.v))

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.axis))

    @property
    def area(self) -> float:
        """Area of one radiating side (rectangle) or of the lateral surface (cylinder), m^2."""
        if self.is_2d:
            return self.length_u * self.length_v
        return 2.0 * math.pi * self.radius * self.length

    @property
    def normal(self) -> np.ndarray:
        """Return the unit normal u x v of a rectangle (the radiating side for sides = 1)."""
        c = np.cross(self.u, self.v)
        return c / np.linalg.norm(c)


CONDUCTOR_KINDS = ('contact', 'surface', 'node')
CONTACT_MAX_GAP_M = 0.01    # default largest distance of a contact edge from the other surface


@dataclass(frozen=True)
class Conductor:
    """
    A conductor between surfaces (SPEC section 3, ``conductors``).

    kind 'contact': along the edge of ``a`` that lies on (within ``max_gap`` of) ``b``,
    or the other way round; ``conductance`` in W/m/K per metre of contact line.
    kind 'surface': ``conductance`` W/K between surfaces ``a`` and ``b``, spread over
    every node pair by area (node i of a, j of b: ``G w_i w_j``).
    kind 'node': ``conductance`` W/K between dense node ``index_a`` of ``a`` and
    ``index_b`` of ``b`` (on a coarse mesh: the nodes whose cells hold those centres).
    """

    name: str
    kind: str
    a: str
    b: str
    conductance: float
    index_a: int = 0
    index_b: int = 0
    max_gap: float = CONTACT_MAX_GAP_M


@dataclass(frozen=True)
class NodeLimits:
    dense: int = 10
    min: int = 2     # noqa: A003 -- public field: the spacecraft YAML key node_limits.min
    max: int = 10    # noqa: A003 -- public field: the spacecraft YAML key node_limits.max
    kappa_lower: float = 38.0
    kappa_upper: float = 306.0


@dataclass(frozen=True)
class SolverSettings:
    dt: float = 0.1
    horizon: float = 50.0
    sink_temperature: float = 2.7

    @property
    def n_steps(self) -> int:
        return int(round(self.horizon / self.dt))


@dataclass(frozen=True)
class Environment:
    altitude_km: float = 500.0
    solar_constant: float = 1361.0
    albedo: float = 0.30
    earth_ir: float = 237.0
    earth_radius_km: float = 6371.0


@dataclass(frozen=True)
class Spacecraft:
    name: str
    materials: Mapping[str, Material]
    surfaces: tuple
    node_limits: NodeLimits = field(default_factory=NodeLimits)
    solver: SolverSettings = field(default_factory=SolverSettings)
    environment: Environment = field(default_factory=Environment)
    conductors: tuple = ()                                  # of Conductor
    dissipation: Mapping[str, float] = field(default_factory=dict)   # surface -> W
    sha256: str = ''
    source: str = ''

    def __hash__(self) -> int:        # materials is a dict: hash by content hash
        return hash((self.sha256, self.name))

    @property
    def surface_names(self) -> list:
        return [s.name for s in self.surfaces]

    def surface_index(self, name: str) -> int:
        for i, s in enumerate(self.surfaces):
            if s.name == name:
                return i
        names = ', '.join(self.surface_names)
        raise SpacecraftError(f'unknown surface {name!r} (surfaces: {names})')

    def material_of(self, surface: Surface) -> Material:
        return self.materials[surface.material]

    @cached_property
    def dense_nodalization(self) -> tuple:
        return tuple(self.node_limits.dense for _ in self.surfaces)

    def uniform_nodalization(self, n: int) -> tuple:
        return tuple(n for _ in self.surfaces)

    def node_total(self, nodalization: Sequence[int]) -> int:
        return sum(s.node_count(int(n)) for s, n in zip(self.surfaces, nodalization))

    @cached_property
    def n_dense(self) -> int:
        return self.node_total(self.dense_nodalization)

    def offsets(self, nodalization: Sequence[int]) -> np.ndarray:
        """Start index of every surface (plus the total at the end) in a node vector."""
        counts = [s.node_count(int(n)) for s, n in zip(self.surfaces, nodalization)]
        return np.concatenate([[0], np.cumsum(counts)]).astype(int)

    @cached_property
    def dense_offsets(self) -> np.ndarray:
        """Return :meth:`offsets` of the dense nodalization (read-only, computed once)."""
        off = self.offsets(self.dense_nodalization)
        off.setflags(write=False)
        return off

    def dense_slices(self) -> list:
        return list(self._dense_slices)

    @cached_property
    def _dense_slices(self) -> tuple:
        off = self.dense_offsets
        return tuple(slice(int(off[i]), int(off[i + 1])) for i in range(len(self.surfaces)))

    def check_nodalization(self, nodalization: Sequence[int]) -> tuple:
        """Validate a per-surface nodalization against the node limits; return it as a tuple."""
        nod = tuple(int(n) for n in nodalization)
        if len(nod) != len(self.surfaces):
            raise SpacecraftError(f'nodalization has {len(nod)} entries, the spacecraft has '
                                  f'{len(self.surfaces)} surfaces')
        lo, hi = self.node_limits.min, self.node_limits.max
        for s, n in zip(self.surfaces, nod):
            if not lo <= n <= hi:
                raise SpacecraftError(f'nodes for surface {s.name!r} = {n} is outside '
                                      f'node_limits [{lo}, {hi}]')
        return nod

    def conductor_index(self, name: str) -> int:
        for i, c in enumerate(self.conductors):
            if c.name == name:
                return i
        raise SpacecraftError(f'unknown conductor {name!r}')

    def dissipation_w(self) -> np.ndarray:
        """(S,) constant internal dissipation of every surface, W (0 where none)."""
        return np.array([float(self.dissipation.get(s.name, 0.0)) for s in self.surfaces])

    def with_materials(self, **updates: Material) -> 'Spacecraft':
        mats = dict(self.materials)
        mats.update(updates)
        return dataclasses.replace(self, materials=mats)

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
The heat-balance correction of a coarse network: its cell rates made the dense model's.

A coarse network (LF's 3 x 3 cells) misjudges the heat flow of its cells: conduction
between cell centres, the emission of a cell at its mean temperature, view factors taken
from the nearest dense node, and the fine structure inside a cell, which it cannot see.
The physics floor (:mod:`~thermal_piml_ros.models.piml`) corrects that once per segment,
as the tau correction of a full-approximation multigrid scheme does: at the segment's
start the coarse state ``x`` gets a constant extra power per coarse node

    tau = C_c * (L U)^-1 L (C^-1 p(T_ref)) - p_c(x)

with ``p`` the dense model's net power per node (loads, conduction, emission and
exchange: :meth:`~.fine_structure.DenseDecayOperator.power`) at the dense field
``T_ref``, ``C`` the dense capacities, ``L`` the temperature down-sampling, ``U`` the
up-sampling, ``p_c`` the coarse network's own net power at ``x`` (its down-sampled
loads included) and ``C_c`` its capacities. With it, the coarse network starts the
segment at the cell rates of the dense model, ``d/dt (L U)^-1 L T``, and its own
dynamics carry the change over the segment. ``x`` lives in the coordinates of the
projector of :mod:`.fine_structure` (``U x = P T``), so ``U x + F`` is the dense state
with no jump at a segment start.

``T_ref`` is the segment's up-sampled coarse start with the fine part it reaches at the
segment's end (``U x + F(t_end)``; the exchange between nodes held at ``U x``'s:
:meth:`~.fine_structure.DenseDecayOperator.power_near`): the fine part relaxes within
minutes, and its relaxed value stands for it over the segment better than its start
(``docs/learning.md``). At a
steady state of the dense model (``p = 0``) the corrected coarse network does not move
(``test/unit/test_floor_segments.py``).
"""
from __future__ import annotations

import numpy as np
from thermal_piml_ros.physics.explicit_solver import power_jit
from thermal_piml_ros.physics.fine_structure import coarse_weights, dense_decay_operator
from thermal_piml_ros.physics.resampling import load_downsampler, temperature_downsampler


def coarse_state(sc, nodalization: tuple, T) -> np.ndarray:
    """Return ``x = (L U)^-1 L T`` (external coarse order) of dense ``T`` (N,): ``U x = P T``."""
    nod = tuple(int(n) for n in nodalization)
    return coarse_weights(sc, nod) @ (temperature_downsampler(sc, nod) @ np.asarray(T, float))


def dense_cell_rates(physics, nodalization: tuple, p) -> np.ndarray:
    """Return ``(L U)^-1 L C^-1 p`` (external coarse order), K/s, of a dense heat flow ``p``."""
    op = dense_decay_operator(physics)
    return coarse_state(physics.sc, nodalization, np.asarray(p, float) / op.capacity)


def heat_balance_correction(physics, net, x, p_ref, Q) -> np.ndarray:
    """
    Return the correction ``tau`` (P,) W (``net``'s internal order) of the module docstring.

    ``net``: a fixed-layout coarse network; ``x`` (P,) its coarse state (internal order);
    ``p_ref`` (N,) W the dense model's net heat flow at the reference field; ``Q`` (N,) W
    the dense loads of the segment.
    """
    sc, nod = physics.sc, tuple(net.nodalization)
    rates = net.to_internal(dense_cell_rates(physics, nod, p_ref))
    q_c = net.to_internal(load_downsampler(sc, nod) @ np.asarray(Q, float))
    own = np.asarray(power_jit(net.op, np.asarray(x, float), q_c))
    inv_c = np.asarray(net.op.inv_c, float)
    return np.where(inv_c > 0, rates / np.where(inv_c > 0, inv_c, 1.0) - own, 0.0)

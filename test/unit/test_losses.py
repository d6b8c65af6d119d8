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

"""The training loss L = L_m + L_c exactly as SPEC section 2."""
import math

import numpy as np
from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
from thermal_piml_ros.learning.losses import (cost_loss, matching_loss, node_cost, node_weights,
                                              PimlLoss)
import torch


def test_node_weights_are_10_on_1d_surfaces_and_1_on_2d_surfaces():
    sc = load_spacecraft()
    w = node_weights(sc)
    assert w.shape == (830,)
    assert (w == 1.0).sum() == 800 and (w == 10.0).sum() == 30
    for surface, sl in zip(sc.surfaces, sc.dense_slices()):
        assert np.all(w[sl] == (1.0 if surface.is_2d else 10.0))


def test_matching_loss_matches_the_spec_formula():
    sc = load_spacecraft()
    rng = np.random.default_rng(0)
    pred, target = rng.normal(300, 5, (4, 830)), rng.normal(300, 5, (4, 830))
    w = node_weights(sc)
    want = np.sum(w * np.mean((pred - target) ** 2, axis=0)) / 830
    got = matching_loss(torch.tensor(pred), torch.tensor(target), torch.tensor(w))
    assert math.isclose(float(got), want, rel_tol=1e-12)


def test_cost_loss_matches_the_spec_formula_at_its_limits_and_between():
    sc = load_spacecraft()
    lim = sc.node_limits
    is_2d = torch.tensor([s.is_2d for s in sc.surfaces])
    n2 = torch.full((1, 11), 2.0, dtype=torch.float64)
    n6 = torch.full((1, 11), 6.0, dtype=torch.float64)
    assert float(node_cost(n2, is_2d)) == 38 and float(node_cost(n6, is_2d)) == 306
    assert math.isclose(float(cost_loss(n2, is_2d, lim.kappa_lower, lim.kappa_upper)), 1e-4)
    assert math.isclose(float(cost_loss(n6, is_2d, lim.kappa_lower, lim.kappa_upper)), 1.0)
    n = torch.tensor([[3.0] * 11, [2.5] * 8 + [7.0] * 3], dtype=torch.float64)
    tau = np.array([8 * 9 + 3 * 3, 8 * 6.25 + 3 * 7.0])
    kappa = (tau - 38) / (306 - 38) - 1
    want = np.mean(10 ** (4 * kappa))
    assert math.isclose(float(cost_loss(n, is_2d, 38, 306)), want, rel_tol=1e-12)


def test_cost_loss_gradient_uses_relaxed_counts():
    sc = load_spacecraft()
    loss = PimlLoss(sc)
    n = torch.full((1, 11), 3.3, dtype=torch.float64, requires_grad=True)
    lc = loss.cost(n)
    lc.backward()
    scale = float(lc.detach()) * math.log(10) * 4 / (306 - 38)
    for s, surface in enumerate(sc.surfaces):
        d = 2 * 3.3 if surface.is_2d else 1.0
        assert math.isclose(float(n.grad[0, s]), scale * d, rel_tol=1e-10)


def test_total_loss_is_matching_plus_cost_and_the_ann_has_no_cost():
    sc = load_spacecraft()
    loss = PimlLoss(sc)
    pred = torch.full((2, 830), 300.0, dtype=torch.float64)
    target = pred + 0.5
    n = torch.full((2, 11), 2.0, dtype=torch.float64)
    total, parts = loss(pred, target, n)
    assert math.isclose(float(total), float(parts['matching'] + parts['cost']))
    want_m = 0.25 * (800 + 300) / 830
    assert math.isclose(float(parts['matching']), want_m, rel_tol=1e-12)
    total_ann, parts_ann = loss(pred, target)
    assert float(parts_ann['cost']) == 0.0 and math.isclose(float(total_ann), want_m)

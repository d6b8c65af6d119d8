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
The fast inference paths equal the reference paths (float reassociation only).

* PIML-A's one-call node choice (:class:`~thermal_piml_ros.models.transfer_net.TransferInference`)
  picks exactly the nodalization of the torch network, and falls back to torch near a
  rounding edge or after the weights changed;
* so a whole PIML-A prediction equals the reference composition (torch choice + padded
  solve) to 1e-9 relative, on a few hundred states, and a PIML-A forecast (one XLA call
  per segment, :mod:`~thermal_piml_ros.physics.segment_solver`; runs of physics floor
  segments in one call) the old piece-by-piece chain to 1e-9 K.
"""
import json

from helpers import floor_segment_reference, REPO_ROOT
import numpy as np
import pytest
from thermal_piml_ros.estimation import forecast as F
from thermal_piml_ros.estimation.model_set import default_orbit_loads
from thermal_piml_ros.models import piml
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.physics import explicit_solver as solver
from thermal_piml_ros.physics.embedded_model import (_on_device, coarse_inputs, dense_output,
                                                     PhysicsSolver)
from thermal_piml_ros.physics.fine_structure import fine_structure
from thermal_piml_ros.physics.network import build_network
from thermal_piml_ros.physics.segment_solver import separable_maps, solve_segment
import torch

REL = 1e-9
ATOL_K = 1e-9           # float reassociation of the resampling (measured below 1e-12 K)
N_STATES = 240
CASES = REPO_ROOT / 'config' / 'cases'


@pytest.fixture(scope='module')
def setup(sc):
    physics = PhysicsSolver(sc)
    model = create_model('piml-a', physics)
    model.novelty = None        # the network's path (the physics floor: test_physics_floor)
    loads = default_orbit_loads(sc)
    return physics, model, loads


@pytest.fixture(scope='module')
def states(setup, sc):
    """
    Return (T0, Q) (N_STATES, N_d): orbit loads and smooth random fields from 150 to 380 K.

    The loads are at random positions, some with an extra local load; the fields have a
    per-surface level, gradient and noise.
    """
    physics, _, loads = setup
    rng = np.random.default_rng(7)
    off = sc.offsets(sc.dense_nodalization)
    Q_orbit = [loads(beta, a)[0] for beta in (0.0, 45.0) for a in np.linspace(0, 350, 12)]
    T0, Q = [], []
    for k in range(N_STATES):
        q = Q_orbit[rng.integers(len(Q_orbit))].copy()
        if k % 3 == 0:          # an instrument / heater: extra power on a few nodes
            s = rng.integers(len(sc.surfaces))
            nodes = rng.integers(off[s], off[s + 1], size=rng.integers(1, 6))
            q[nodes] += rng.uniform(1.0, 20.0)
        t = np.empty(sc.n_dense)
        for s in range(len(sc.surfaces)):
            n = off[s + 1] - off[s]
            t[off[s]:off[s + 1]] = (rng.uniform(150.0, 380.0) + rng.normal(0, 5) *
                                    np.linspace(-1, 1, n) + rng.normal(0, rng.uniform(0, 3), n))
        T0.append(np.clip(t, 150.0, 380.0))
        Q.append(q)
    return np.array(T0), np.array(Q)


_REFERENCE_NETS = {}


def reference_network(physics, nod):
    """Assemble the padded network afresh (not from the solver's cache)."""
    if nod in _REFERENCE_NETS:
        return _REFERENCE_NETS[nod]
    n = physics.sc.node_total(nod)
    _REFERENCE_NETS[nod] = _on_device(build_network(
        physics.sc, nod, physics.view_factors, n_pad=solver.bucket_size(n),
        rad_dtype=physics.rad_dtype))
    return _REFERENCE_NETS[nod]


def reference_predict(model, T0, Q):
    """PIML-A's prediction through torch and a freshly assembled padded network."""
    nod = tuple(int(n) for n in model.choose_reference(T0[None], Q[None])[0][0])
    net = reference_network(model.physics, nod)
    return model.physics.solve_network(net, T0, Q, model.physics.n_steps(None),
                                       model.cfg.increment), nod


def test_fast_choice_is_the_torch_choice(setup, states):
    _, model, _ = setup
    T0, Q = states
    fast = model.fast.nodes(T0, Q)
    with torch.no_grad():
        ref = model.net(torch.from_numpy(model.featurizer(T0, Q)))[0].numpy()
    assert np.max(np.abs(fast - ref)) < 0.01 * piml.ROUND_MARGIN
    assert np.array_equal(model.choose(T0, Q)[0], model.choose_reference(T0, Q)[0])
    assert model.choose(T0, Q)[1] is None


def test_near_a_rounding_edge_or_after_training_torch_decides(setup, states, monkeypatch):
    _, model, _ = setup
    T0, Q = states[0][:2], states[1][:2]
    counts, sure = model.fast(T0, Q)
    assert sure.all()
    calls = []
    reference = model.choose_reference

    def spy(t, q):
        calls.append(len(t))
        return reference(t, q)
    monkeypatch.setattr(model, 'choose_reference', spy)
    monkeypatch.setattr(model.fast, '_fn', lambda *a: (counts + 1, np.array([True, False])))
    chosen = model.choose(T0, Q)[0]     # row 0 from the fast path, row 1 from torch
    assert calls == [1]
    assert np.array_equal(chosen[0], counts[0] + 1)
    assert np.array_equal(chosen[1], reference(T0, Q)[0][1])
    monkeypatch.undo()
    head = model.net.head
    saved = head.bias.detach().clone()
    try:
        with torch.no_grad():
            head.bias[:model.cfg.n_surfaces] += 2.0     # in place: the copy must follow
        assert np.array_equal(model.choose(T0, Q)[0], model.choose_reference(T0, Q)[0])
    finally:
        with torch.no_grad():
            head.bias.copy_(saved)
    assert np.array_equal(model.choose(T0, Q)[0], model.choose_reference(T0, Q)[0])


def test_piml_a_prediction_equals_the_reference_path(setup, states):
    physics, model, _ = setup
    T0, Q = states
    for k in range(N_STATES):
        ref, nod = reference_predict(model, T0[k], Q[k])
        pred = model.predict(T0[k], Q[k])
        assert pred.nodalization == nod
        np.testing.assert_allclose(pred.temperatures_K, ref, rtol=REL, atol=0)
    out, nods = model.predict_batch(T0[:16], Q[:16])     # the batched path as well
    for k in range(16):
        np.testing.assert_allclose(out[k], reference_predict(model, T0[k], Q[k])[0],
                                   rtol=REL, atol=0)


def reference_chain(model, T0, Q_seg, bounds, seg_bounds):
    """
    PimlModel.chain_segments the old way, piece by piece.

    Torch choice, a freshly assembled padded network, the resampling matrices in numpy,
    one rollout per piece.
    """
    sc = model.sc
    T, out, nods = np.asarray(T0, float), [], []
    carry = None            # (x, F, U x) at the end of a floor segment, numpy's
    for s in range(len(seg_bounds) - 1):
        a, b = seg_bounds[s], seg_bounds[s + 1]
        ends = bounds[(bounds > a) & (bounds <= b)]
        floored = model.novelty is not None and \
            bool(model.novelty.floor(T[None], Q_seg[s][None]).outside[0])
        if floored:     # the physics floor: LF's output form (refined: padded layout) + fine
            nod = tuple(int(n) for n in model.floor_nodalizations(Q_seg[s][None])[0][0])
            shift, increment = None, piml.FLOOR_INCREMENT
            net = model.physics.network(nod, 'fixed') if nod == model.floor_nodalization \
                else reference_network(model.physics, nod)
        else:
            nod_rows, shift = model.choose_reference(T[None], Q_seg[s][None])
            nod, increment = tuple(int(n) for n in nod_rows[0]), model.cfg.increment
            net = reference_network(model.physics, nod)
        pieces = np.diff(np.concatenate([[a], ends]))
        if floored and nod == model.floor_nodalization:   # a floor segment, numpy's
            if carry is None:       # a floor stretch starts here
                carry = model.floor_start(net, T)
            dense, *carry = floor_segment_reference(model.physics, net, *carry, Q_seg[s],
                                                    pieces)
            out.append(dense)
            T = dense[-1]
            nods.append(list(nod))
            continue
        carry = None
        T0c, Qc = coarse_inputs(sc, nod, T, Q_seg[s])
        fine = fine_structure(model.physics, nod, T, Q_seg[s]) if floored else None
        x, res = net.to_internal(T0c, 1.0), []
        for n in pieces:
            x = np.asarray(solver.rollout_jit(net.op, x, net.to_internal(Qc), int(n)))
            res.append(x)
        dense = dense_output(sc, nod, T, T0c, net.to_external(np.stack(res)), increment)
        if fine is not None:
            dense = np.maximum(dense + fine.at((ends - a) * sc.solver.dt), 0.0)
        if shift is not None:       # PIML-AS: in proportion to the time elapsed in the segment
            sub = np.diff(np.concatenate([[a], ends]))
            dense = dense + (np.cumsum(sub) / (b - a))[:, None] * shift[0][model.surface_of]
        out.append(dense)
        T = dense[-1]
        nods.append(list(nod))
    return np.concatenate(out), nods


@pytest.mark.parametrize('name', ['piml-a', 'piml-as'])
def test_piml_forecast_equals_the_reference_chain(setup, states, monkeypatch, name):
    physics, model, loads = setup
    if name != model.name:
        model = create_model(name, physics)
        model.novelty = None
    T0 = states[0][5]
    args = {'initial_temperatures_k': T0, 'beta_deg': 30.0, 'orbit_angle_deg': 40.0,
            'horizon_s': 1270.0, 'output_interval_s': 60.0, 'orbit_loads': loads, 'limits': {},
            'want_dense': True}
    fast = F.forecast(model, **args)
    monkeypatch.setattr(model, 'chain_segments',
                        lambda *a, **kw: reference_chain(model, *a))
    ref = F.forecast(model, **args)
    assert fast.nodalizations == ref.nodalizations
    np.testing.assert_allclose(fast.temperatures_k, ref.temperatures_k, rtol=0, atol=ATOL_K)


def patch_loads(sc, loads, angles=(90.0, 120.0), watts=30.0):
    """Return orbit loads plus ``watts`` on a 2 x 2 patch of the bench within ``angles``."""
    patch = np.zeros(sc.n_dense)
    off = sc.dense_offsets[sc.surface_index('optical_bench')]
    patch[off + np.array([11, 12, 21, 22])] = watts / 4

    def out(beta, angle):
        Q, eclipse = loads(beta, angle)
        inside = angles[0] <= float(angle) % 360.0 < angles[1]
        return (Q + patch if inside else Q), eclipse
    return out


@pytest.mark.parametrize('start', ['example', 'hot', 'hot+patch'])
def test_floor_runs_equal_the_floor_segment_by_segment(setup, sc, monkeypatch, start):
    """
    Runs of floor segments in one call = one segment at a time, decisions included.

    From the shipped forecast example (an HF periodic state: piml-a's first segments are
    inside its training data, the chained ones outside), from a uniform hot start (every
    segment on the floor) and from the hot start with a local load on the bench for part of
    the horizon (those floor segments refined: the bench at the dense count, each solved on
    its own). The reference decides, and solves, one segment at a time.
    """
    physics, _, loads = setup
    model = create_model('piml-a', physics)
    assert model.novelty is not None and model.refinement is not None
    case = json.loads((CASES / 'forecast_orbit_beta30.json').read_text())
    T0 = np.asarray(case['initial_temperatures_K']) if start == 'example' else \
        np.full(sc.n_dense, 330.0)
    args = {'initial_temperatures_k': T0, 'beta_deg': 30.0, 'orbit_angle_deg': 60.0,
            'horizon_s': 2000.0, 'output_interval_s': 60.0,
            'orbit_loads': patch_loads(sc, loads) if 'patch' in start else loads,
            'limits': {}, 'want_dense': True}
    fast = F.forecast(model, **args)
    monkeypatch.setattr(model, 'chain_segments',
                        lambda *a, **kw: reference_chain(model, *a))
    ref = F.forecast(model, **args)
    floor = [list(model.floor_nodalization)]
    n_floor = sum(n == floor[0] for n in fast.nodalizations)
    bench = sc.surface_index('optical_bench')
    refined = [n for n in fast.nodalizations if n[bench] == sc.dense_nodalization[bench]]
    if start == 'example':
        assert 0 < n_floor < len(fast.nodalizations)      # both kinds, so runs are cut
    elif start == 'hot':
        assert n_floor == len(fast.nodalizations)
    else:           # runs cut by the refined segments; the bench alone refined in those
        assert 0 < n_floor and len(refined) > 0 and n_floor + len(refined) == \
            len(fast.nodalizations)
        assert all(np.count_nonzero(np.subtract(n, floor[0])) == 1 for n in refined)
        assert 'dense mesh on optical_bench in' in fast.message
    assert fast.nodalizations == ref.nodalizations
    np.testing.assert_allclose(fast.temperatures_k, ref.temperatures_k, rtol=0, atol=ATOL_K)


@pytest.mark.parametrize('increment', [True, False])
def test_segment_solve_equals_the_matrix_path_piece_by_piece(setup, states, sc, increment):
    """One XLA call per segment (separable resampling) = numpy matrices + rollout per piece."""
    physics, _, _ = setup
    T0, Q = states
    rng = np.random.default_rng(3)
    lim = sc.node_limits
    nods = [sc.dense_nodalization, (lim.min,) * len(sc.surfaces)] + [
        tuple(int(n) for n in rng.integers(lim.min, lim.max + 1, len(sc.surfaces)))
        for _ in range(2)]
    for k, nod in enumerate(nods):
        net = physics.padded_network(nod)
        pieces = [[100, 400], [500], [7, 1, 0, 492], [250, 250]][k]
        fast = solve_segment(net, separable_maps(sc, nod, net.n_pad), T0[k], Q[k], pieces,
                             increment)
        T0c, Qc = coarse_inputs(sc, nod, T0[k], Q[k])
        x, res = net.to_internal(T0c, 1.0), []
        for n in pieces:
            x = np.asarray(solver.rollout_jit(net.op, x, net.to_internal(Qc), n))
            res.append(x)
        ref = dense_output(sc, nod, T0[k], T0c, net.to_external(np.stack(res)), increment)
        assert fast.shape == ref.shape == (len(pieces), sc.n_dense)
        if nod == sc.dense_nodalization:        # the maps are the identity: exact
            assert np.array_equal(fast, ref)
        np.testing.assert_allclose(fast, ref, rtol=0, atol=ATOL_K)

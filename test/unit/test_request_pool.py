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

"""The request pool, the predict batcher and the compute budget (issues 12 and 15)."""
import threading
import time

from helpers import REPO_ROOT
import numpy as np
import pytest

from thermal_piml_ros.estimation.batched_prediction import ComputeBudget, PredictionBatcher
from thermal_piml_ros.estimation.model_set import ModelSet
from thermal_piml_ros.estimation.prediction_service import PreparedPrediction, solve_prepared
from thermal_piml_ros.estimation.request_pool import default_workers, PoolBusy, RequestPool
from thermal_piml_ros.physics.batch_solver import batch_shape
from thermal_piml_ros.physics.explicit_solver import bucket_size


def blocked_pool(**kw):
    """Start a one-worker pool whose worker is held by a first request until ``gate`` is set."""
    pool = RequestPool(workers=1, **kw)
    gate = threading.Event()
    first = pool.submit('hold', lambda _: gate.wait(5.0), None)
    time.sleep(0.05)
    return pool, gate, first


def test_pool_answers_each_request_and_refuses_beyond_its_queue():
    assert default_workers() >= 1
    pool, gate, first = blocked_pool(max_pending=3)
    futs = [pool.submit('sq', lambda x: x * x, k) for k in range(3)]
    with pytest.raises(PoolBusy, match='busy: 3 requests already queued'):
        pool.submit('sq', lambda x: x * x, 9)
    gate.set()
    assert [f.result(5) for f in futs] == [0, 1, 4]
    bad = pool.submit('div', lambda x: 1 / x, 0)
    with pytest.raises(ZeroDivisionError):
        bad.result(5)
    assert pool.submit('sq', lambda x: x * x, 5).result(5) == 25      # the worker survived
    assert pool.stats.refused == 1 and pool.stats.completed == 6
    pool.shutdown()
    with pytest.raises(PoolBusy, match='shutting down'):
        pool.submit('sq', lambda x: x, 1)


def test_requests_queued_together_are_batched_by_kind_and_key_in_order():
    calls = []

    def batcher(reqs):
        calls.append(list(reqs))
        return [ValueError('odd') if r % 2 else r * 10 for r in reqs]

    pool, gate, _ = blocked_pool(max_batch=3)
    pool.register_batcher('p', batcher)
    futs = [pool.submit('p', None, k, batch_key='a') for k in (0, 1, 2, 4)]
    other = pool.submit('p', None, 6, batch_key='b')
    gate.set()
    assert futs[0].result(5) == 0 and futs[2].result(5) == 20 and futs[3].result(5) == 40
    with pytest.raises(ValueError, match='odd'):
        futs[1].result(5)
    assert other.result(5) == 60
    assert calls == [[0, 1, 2], [4], [6]]                # first come, first batched
    assert pool.stats.largest_batch == 3
    pool.shutdown()


# ----------------------------------------------------------------------------- predictions

@pytest.fixture(scope='module')
def models():
    from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
    from thermal_piml_ros.physics.embedded_model import PhysicsSolver
    sc = load_spacecraft(REPO_ROOT / 'config' / 'spacecraft.yaml')
    return ModelSet(PhysicsSolver(sc), {'piml-a': REPO_ROOT / 'models' / 'piml_a.pt'},
                    warm_up=False)


def preps(models, name, n, horizon=50.0, seed=0):
    rng = np.random.default_rng(seed)
    N = models.physics.sc.n_dense
    mdl, note = models.get(name)
    return [PreparedPrediction(name, mdl, note, 270 + 40 * rng.random(N),
                               rng.random(N) * (1 + 3 * k), horizon) for k in range(n)]


@pytest.mark.parametrize('name', ['piml-a', 'hf'])
def test_batched_answers_are_those_of_single_requests(models, name):
    batcher = PredictionBatcher(models, max_batch=4)
    reqs = preps(models, name, 4)
    if name == 'piml-a':
        mdl = models.models['piml-a']
        nod, _ = mdl.choose(np.stack([p.T0 for p in reqs]), np.stack([p.Q for p in reqs]))
        steps = models.physics.n_steps(50.0)
        buckets = {bucket_size(models.physics.sc.node_total(tuple(r))) for r in nod}
        for b in buckets:
            batcher.compile(('piml-a', b, batch_shape(4), steps))
        sizes = []
        real = mdl.solve_batch
        mdl.solve_batch = lambda T0, Q, h: (sizes.append(len(T0)), real(T0, Q, h))[1]
        try:
            batched = batcher(reqs)
        finally:
            del mdl.solve_batch
        assert sizes and max(sizes) >= 2                  # solved together, not one by one
    else:
        assert batcher.batch_key(reqs[0]) is None             # spread over the workers
        batched = batcher(reqs)
    for p, b in zip(reqs, batched):
        single = solve_prepared(models, p)
        assert b.model == single.model == name
        assert b.nodalization == single.nodalization
        assert (b.message, b.physics_floor) == (single.message, single.physics_floor)
        np.testing.assert_allclose(b.temperatures_k, single.temperatures_k, rtol=0, atol=1e-9)
        assert np.abs(b.temperatures_k - p.T0).max() > 1e-3       # it did predict something


def test_a_bad_request_in_a_batch_fails_alone(models):
    batcher = PredictionBatcher(models, max_batch=4)
    reqs = preps(models, 'lf', 3)
    reqs[1].Q = np.full(models.physics.sc.n_dense, np.nan)
    out = batcher(reqs)
    assert isinstance(out[1], Exception)
    assert not isinstance(out[0], Exception) and not isinstance(out[2], Exception)


def test_budget_refuses_requests_that_cost_too_much_and_says_what_is_allowed(models):
    budget = ComputeBudget(models, max_compute_s=1.0, seconds_per_node_step=2e-8)
    long_hf = preps(models, 'hf', 1, horizon=6 * 3600.0)[0]
    assert budget.estimate_s(long_hf) == pytest.approx(
        216000 * models.physics.sc.n_dense * 2e-8)
    with pytest.raises(ValueError, match=r'service.max_compute_s = 1 s.*horizon up to (\d+) s'):
        budget.check(long_hf)
    try:
        budget.check(long_hf)
    except ValueError as exc:
        allowed = float(str(exc).split('horizon up to ')[1].split(' s')[0])
    budget.check(preps(models, 'hf', 1, horizon=allowed * 0.99)[0])
    budget.check(preps(models, 'persistence', 1, horizon=6 * 3600.0)[0])     # free
    budget.check(preps(models, 'lf', 1, horizon=6 * 3600.0)[0])       # 81 nodes: 0.35 s
    piml = preps(models, 'piml-a', 1, horizon=6 * 3600.0)[0]           # its chosen bucket
    assert 0 < budget.estimate_s(piml) < budget.estimate_s(long_hf)
    budget.max_compute_s = 0.0                                           # no budget
    budget.check(long_hf)
    assert budget.calibrate(horizon_s=5.0) > 0


def test_a_capped_kind_never_takes_the_last_worker():
    """With forecasts capped at one of two workers, a prediction is served while one runs."""
    pool = RequestPool(workers=2, kind_limits={'forecast': 1})
    gate, started = threading.Event(), []

    def long_job(k):
        started.append(k)
        gate.wait(5.0)
        return k

    slow = [pool.submit('forecast', long_job, k) for k in range(3)]
    time.sleep(0.1)
    assert started == [0]                      # the second forecast waits for the lane
    quick = pool.submit('predict', lambda x: x + 1, 41)
    assert quick.result(2.0) == 42             # served by the free worker meanwhile
    assert not slow[1].done()
    gate.set()
    assert [f.result(5.0) for f in slow] == [0, 1, 2]     # the capped kind keeps its order
    assert started == [0, 1, 2]
    pool.shutdown()
    with pytest.raises(ValueError, match='kind_limits must be >= 1'):
        RequestPool(workers=1, kind_limits={'forecast': 0})


def test_run_computes_in_the_callers_thread_when_a_slot_is_free():
    pool = RequestPool(workers=1)
    caller = threading.get_ident()
    assert pool.run('sq', lambda x: (x * x, threading.get_ident()), 7) == (49, caller)
    with pytest.raises(ZeroDivisionError):
        pool.run('div', lambda x: 1 / x, 0)              # its exception, as from a future
    assert pool.stats.submitted == 2 and pool.stats.completed == 2
    pool.shutdown()


def test_run_keeps_the_bound_of_workers_computations_at_once():
    """A run while every slot is taken waits in the queue; a queued item waits for a slot."""
    pool, gate, first = blocked_pool()
    caller = threading.get_ident()
    out = []
    t = threading.Thread(target=lambda: out.append(pool.run('id', lambda _: threading.get_ident(),
                                                            None)))
    t.start()
    time.sleep(0.1)
    assert out == [] and pool.pending() == 1           # queued behind the held worker
    gate.set()
    t.join(5.0)
    assert out and out[0] not in (caller, t.ident)     # served by the pool's worker
    assert first.result(5.0)

    inside, release = threading.Event(), threading.Event()

    def held(_):
        inside.set()
        return release.wait(5.0)
    runner = threading.Thread(target=lambda: pool.run('hold', held, None))
    runner.start()
    assert inside.wait(5.0)                            # the one slot, in the caller's thread
    queued = pool.submit('sq', lambda x: x * x, 3)
    time.sleep(0.1)
    assert not queued.done()                           # the worker waits for the slot
    release.set()
    assert queued.result(5.0) == 9
    runner.join(5.0)
    pool.shutdown()


def test_run_joins_a_batch_through_the_queue_when_batching_is_on():
    calls = []
    pool = RequestPool(workers=1, max_batch=4)
    pool.register_batcher('p', lambda reqs: calls.append(list(reqs)) or [r + 1 for r in reqs])
    assert pool.run('p', None, 1, batch_key='k') == 2
    single = RequestPool(workers=1, max_batch=1)
    single.register_batcher('p', lambda reqs: calls.append(list(reqs)) or [r + 1 for r in reqs])
    assert single.run('p', None, 5, batch_key='k') == 6     # batcher of one, here
    assert calls == [[1], [5]]
    pool.shutdown()
    single.shutdown()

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
`thermal-piml bench`: timing of every model (SPEC section 11), JSON output.

All figures are medians over ``--repeats`` timed runs after warm-up (compiles
excluded), per sample of ``solver.horizon`` simulated seconds (50 s, 500
explicit steps by default). Inputs are realistic: orbit loads of the
spacecraft at beta = 30 deg and initial temperatures from an HF orbit
rollout. Learned models that cannot be loaded are reported as null with the
reason under ``unavailable``. ``piml_new_nodalization_ms`` is the first prediction
at a nodalization not seen before (network assembly included; the median over 12).
``forecast_<model>_ms``: one full-orbit forecast (:data:`FORECAST_HORIZON_S` at a
:data:`FORECAST_INTERVAL_S` output interval, beta 30 deg, no schedule) per model, the
loads included (``estimation/forecast.py``); hf over ``--repeats // 10`` runs.
"""
from __future__ import annotations

import os
import platform
import statistics
import sys
import time

import numpy as np

from thermal_piml_ros.cli.common import add_spacecraft_argument, emit_json, spacecraft_from
from thermal_piml_ros.common.errors import one_line
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.physics.embedded_model import PhysicsSolver

BATCH = 256
FORECAST_HORIZON_S = 5400.0     # about one orbit
FORECAST_INTERVAL_S = 60.0
FORECAST_MODELS = ('piml-a', 'lf', 'hf', 'piml-as')
SPIN_UP_ORBITS = 20             # HF orbits from 280 K to the bench's periodic start state
FLOOR_START_K = 330.0           # the uniform start of piml_a_floor_ms (outside the data)


def add_arguments(p) -> None:
    add_spacecraft_argument(p)
    p.add_argument('--repeats', type=int, default=30, help='timed runs per figure (default 30)')
    p.add_argument('--batch', type=int, default=BATCH,
                   help=f'batch size for hf_batch_samples_per_s (default {BATCH})')
    p.add_argument('--json', default=None, metavar='FILE', help='write the JSON here (and print)')
    p.add_argument('--only', default=None,
                   help='comma-separated subset of: hf,lf,piml-a,piml-as,ann,new-nodalization,'
                        'batch,orbit,grad,forecast')


def _median_ms(fn, repeats: int, warm: int = 3) -> float:
    for _ in range(warm):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def machine_info() -> dict:
    import jax
    import torch
    cpu = platform.processor() or platform.machine()
    try:
        with open('/proc/cpuinfo') as fh:
            for line in fh:
                if line.startswith('model name'):
                    cpu = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    return {'cpu': cpu, 'cores': os.cpu_count(), 'python': sys.version.split()[0],
            'platform': platform.platform(), 'jax': jax.__version__,
            'jax_backend': jax.default_backend(), 'torch': torch.__version__,
            'numpy': np.__version__}


def bench_inputs(physics: PhysicsSolver, beta: float = 30.0):
    """
    Return (T0, Q_seq, Q): orbit loads at ``beta`` and a state of the periodic HF orbit.

    T0 is inside the learned models' training data (the state of the orbit after
    :data:`SPIN_UP_ORBITS` HF orbits from 280 K), so ``piml_*_ms`` time the learned path;
    ``piml_a_floor_ms`` times a request outside it (:data:`FLOOR_START_K` uniform).
    """
    from thermal_piml_ros.geometry.orbit import orbit_period_s
    from thermal_piml_ros.radiation.cache import orbit_loads
    sc = physics.sc
    period = orbit_period_s(sc.environment)
    segment = sc.solver.horizon
    m = int(np.ceil(period / segment))
    angles = np.arange(m) * segment / period * 360.0
    loads = orbit_loads(sc, beta, angles).loads_W
    T0 = np.full(sc.n_dense, 280.0)
    for _ in range(SPIN_UP_ORBITS):        # to the periodic orbit: a state like the training data
        T0 = physics.solve_orbit(T0, loads)[-1]
    return T0, loads, loads[0]


def hf_grad_fn(physics: PhysicsSolver, T0, Q):
    """Build a jitted gradient of the weighted-MSE training loss w.r.t. the loads, HF network."""
    import jax
    import jax.numpy as jnp

    from thermal_piml_ros.physics import explicit_solver as solver
    sc = physics.sc
    net = physics.network(sc.dense_nodalization, 'fixed')
    n_steps = physics.n_steps(None)
    w = np.concatenate([np.full(s.node_count(sc.node_limits.dense), 1.0 if s.is_2d else 10.0)
                        for s in sc.surfaces])
    w_i = jnp.asarray(net.to_internal(w))
    T0_i = jnp.asarray(net.to_internal(T0, 1.0))
    target = T0_i + 1.0

    def loss(Q_i):
        T = solver.rollout(net.op, T0_i, Q_i, n_steps)
        return jnp.mean(w_i * (T - target) ** 2)
    grad = jax.jit(jax.grad(loss))
    Q_i = jnp.asarray(net.to_internal(Q))
    return lambda: grad(Q_i).block_until_ready()


def new_nodalization_ms(physics: PhysicsSolver, T0, Q, count: int = 12) -> float:
    """
    Return the median time of a first solve at a nodalization never seen before.

    Its padding bucket is already compiled: the time covers assembling the network and its
    resampling matrices, then the solve. Candidates are PIML-like: the two largest 2D
    surfaces and every 1D surface at min..min+2 nodes, the other surfaces at the minimum.
    """
    import itertools

    from thermal_piml_ros.physics.explicit_solver import bucket_size
    sc = physics.sc
    lim = sc.node_limits
    two_d = sorted((i for i, s in enumerate(sc.surfaces) if s.is_2d),
                   key=lambda i: -sc.surfaces[i].area)[:2]
    varied = two_d + [i for i, s in enumerate(sc.surfaces) if not s.is_2d]
    nods = []
    for counts in itertools.product(range(lim.min + 2, lim.min - 1, -1), repeat=len(varied)):
        nod = [lim.min] * len(sc.surfaces)
        for i, n in zip(varied, counts):
            nod[i] = min(n, lim.max)
        nods.append(tuple(nod))
    warm, fresh, seen = [], [], set()
    for nod in nods:                       # one nodalization per bucket compiles it
        b = bucket_size(sc.node_total(nod))
        (fresh if b in seen else warm).append(nod)
        seen.add(b)
    physics.warm_up(padded=warm)
    times = []
    for nod in fresh[:count]:
        t = time.perf_counter()
        physics.solve(T0, Q, nod)
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def _model_or_none(name: str, physics, out: dict, key: str, unavailable: dict):
    """
    Return the model ``name``, or None when it cannot be built.

    On None, ``out[key] = None`` and the reason is in ``unavailable`` (a learned model
    without a checkpoint).
    """
    try:
        return create_model(name, physics)
    except Exception as exc:          # noqa: BLE001 -- reported in the JSON, not fatal
        out[key] = None
        unavailable[name] = one_line(exc)
        return None


def forecast_ms(physics: PhysicsSolver, T0, repeats: int, unavailable: dict) -> dict:
    """{forecast_<model>_ms: median ms} of one full-orbit forecast per model."""
    from thermal_piml_ros.estimation.forecast import forecast
    from thermal_piml_ros.estimation.model_set import default_orbit_loads
    loads = default_orbit_loads(physics.sc)
    out = {'forecast_horizon_s': FORECAST_HORIZON_S, 'forecast_interval_s': FORECAST_INTERVAL_S}
    for name in FORECAST_MODELS:
        key = f'forecast_{name.replace("-", "_")}_ms'
        model = _model_or_none(name, physics, out, key, unavailable)
        if model is None:
            continue
        model.warm_up()

        def run_one():
            forecast(model, initial_temperatures_k=T0, beta_deg=30.0, orbit_angle_deg=0.0,
                     horizon_s=FORECAST_HORIZON_S, output_interval_s=FORECAST_INTERVAL_S,
                     orbit_loads=loads, limits={})
        n = max(3, repeats // 10) if name == 'hf' else repeats
        out[key] = _median_ms(run_one, n, warm=2)
    return out


def run(args) -> int:
    if args.repeats < 1 or args.batch < 1:
        raise ValueError('--repeats and --batch must be >= 1')
    sc = spacecraft_from(args.spacecraft)
    physics = PhysicsSolver(sc)
    only = set(args.only.split(',')) if args.only else None
    want = (lambda k: only is None or k in only)
    T0, Q_seq, Q = bench_inputs(physics)
    out = {'spacecraft': sc.name, 'n_dense': sc.n_dense, 'horizon_s': sc.solver.horizon,
           'dt_s': sc.solver.dt, 'steps_per_sample': physics.n_steps(None),
           'repeats': args.repeats, 'statistic': 'median'}
    unavailable = {}
    for name, key in (('hf', 'hf_ms'), ('lf', 'lf_ms'), ('piml-a', 'piml_a_ms'),
                      ('piml-as', 'piml_as_ms'), ('ann', 'ann_ms')):
        if not want(name):
            continue
        model = _model_or_none(name, physics, out, key, unavailable)
        if model is None:
            continue
        out[key] = _median_ms(lambda: model.predict(T0, Q), args.repeats)
        if hasattr(model, 'last_nodes'):
            out[key.replace('_ms', '_nodes')] = model.last_nodes
        if getattr(model, 'novelty', None) is not None:
            out[key.replace('_ms', '_floored')] = bool(model.predict(T0, Q).floor_note)
        if name == 'piml-a' and getattr(model, 'novelty', None) is not None:
            hot = np.full(sc.n_dense, FLOOR_START_K)
            out['piml_a_floor_ms'] = _median_ms(lambda: model.predict(hot, Q), args.repeats)
    if want('new-nodalization'):
        out['piml_new_nodalization_ms'] = new_nodalization_ms(physics, T0, Q)
    if want('batch'):
        hf = create_model('hf', physics)
        B = args.batch
        TB = np.tile(T0, (B, 1)) + np.random.default_rng(0).normal(0, 1, (B, sc.n_dense))
        QB = np.tile(Q, (B, 1))
        ms = _median_ms(lambda: hf.predict_batch(TB, QB), max(3, args.repeats // 5), warm=1)
        out['hf_batch_samples_per_s'] = B / (ms / 1e3)
        out['hf_batch_size'] = B
    if want('orbit'):
        period = Q_seq.shape[0] * sc.solver.horizon
        ms = _median_ms(lambda: physics.solve_orbit(T0, Q_seq), max(3, args.repeats // 10),
                        warm=1)
        out['orbit_rollout_realtime_factor'] = period / (ms / 1e3)
        out['orbit_rollout_simulated_s'] = period
    if want('grad'):
        out['hf_grad_ms'] = _median_ms(hf_grad_fn(physics, T0, Q), args.repeats)
    if want('forecast'):
        out.update(forecast_ms(physics, T0, args.repeats, unavailable))
    if unavailable:
        out['unavailable'] = unavailable
    out['machine'] = machine_info()
    emit_json(out, None)
    if args.json:
        emit_json(out, args.json)
    return 0

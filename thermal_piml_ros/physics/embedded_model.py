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
The embedded physics model of one spacecraft: dense in, dense out, any nodalization.

:class:`PhysicsSolver` owns the view factors and caches one :class:`Network` per
nodalization. A prediction at nodalization ``nod`` is

    dense T0, Q  --down-sample-->  coarse  --explicit FD solve-->  --up-sample-->  dense T

(:mod:`.resampling`, :mod:`.explicit_solver`). Fixed nodalizations (HF, LF) use the
compressed layout; variable ones (PIML) the padded layout, so every nodalization
inside a bucket reuses one compiled function.

Warm-up (documented): :meth:`PhysicsSolver.warm_up` compiles the fixed layouts it is
given and the buckets of a few nodalizations; afterwards a new nodalization
compiles only when it falls into a bucket not seen before (at most
``len(explicit_solver.BUCKETS)`` compiles in total for any number of nodalizations).
"""
from __future__ import annotations

import functools
import time

import jax
import numpy as np

from thermal_piml_ros.common.constants import DEFAULT_TEMPERATURE_K
from thermal_piml_ros.common.jax_setup import configure_jax
from thermal_piml_ros.common.validation import check_dense
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.physics import explicit_solver as solver
from thermal_piml_ros.physics.network import (build_network, check_stability, max_stable_dt,
                                              Network, stability_rows)
from thermal_piml_ros.physics.resampling import (load_downsampler, temperature_downsampler,
                                                 upsampler)

T_STABILITY_FLOOR = 400.0   # K: the stability check assumes temperatures up to at least this
MAX_HORIZON_S = 6 * 3600.0  # s: longest prediction horizon accepted


def default_view_factors(sc: Spacecraft):
    """
    (F, F_space) on the dense mesh from the Monte Carlo ray tracer (cached on disk).

    Rays that end on the insulated back of a one-sided face or inside a cylinder
    (e.g. bench nodes under the protrusion's footprint) reach neither another node
    nor space: that fraction is taken out of F_space, i.e. it is not emitted
    (it returns to the emitter), instead of being lost to deep space.
    """
    from thermal_piml_ros.radiation.cache import view_factors
    vf = view_factors(sc)
    blocked = 0.0 if vf.F_blocked is None else vf.F_blocked
    return vf.F, np.clip(vf.F_space - blocked, 0.0, 1.0)


def _on_device(net: Network) -> Network:
    """Move the operator's arrays to the JAX device once (not on every call)."""
    return net._replace(op=jax.device_put(net.op))


class PhysicsSolver:
    """Embedded FD model of ``sc`` (view factors looked up once, networks cached)."""

    def __init__(self, sc: Spacecraft, view_factors=None, rad_dtype=np.float32):
        configure_jax()
        self.sc = sc
        self.view_factors = default_view_factors(sc) if view_factors is None else view_factors
        self.rad_dtype = rad_dtype
        self.n_dense = sc.n_dense
        self._stability = {}

    # ------------------------------------------------------------------ networks
    @functools.lru_cache(maxsize=64)
    def fixed_network(self, nodalization: tuple) -> Network:
        return _on_device(build_network(self.sc, nodalization, self.view_factors,
                                        compress=True, rad_dtype=self.rad_dtype))

    @functools.lru_cache(maxsize=4096)
    def padded_network(self, nodalization: tuple) -> Network:
        n = self.sc.node_total(nodalization)
        return _on_device(build_network(self.sc, nodalization, self.view_factors,
                                        n_pad=solver.bucket_size(n), rad_dtype=self.rad_dtype))

    def network(self, nodalization, layout: str = 'padded') -> Network:
        nod = self.sc.check_nodalization(nodalization)
        return self.fixed_network(nod) if layout == 'fixed' else self.padded_network(nod)

    def check_stable(self, net: Network, T0) -> None:
        key = (net.nodalization, net.n_pad, net.op.rad.shape)
        entry = self._stability.get(key)
        if entry is None:           # the rows and the limit at the floor, once per network
            rows = stability_rows(net.op)
            entry = self._stability[key] = (rows, max_stable_dt(rows, T_STABILITY_FLOOR))
        t_max = float(np.max(T0))
        if t_max <= T_STABILITY_FLOOR and self.sc.solver.dt <= entry[1]:
            return
        check_stability(self.sc, net, max(t_max, T_STABILITY_FLOOR), entry[0])

    # ------------------------------------------------------------------ checks
    def n_steps(self, horizon_s: float | None) -> int:
        dt = self.sc.solver.dt
        horizon = self.sc.solver.horizon if horizon_s is None else float(horizon_s)
        if not np.isfinite(horizon) or not 0 <= horizon <= MAX_HORIZON_S:
            raise ValueError(f'horizon_s must be within [0, {MAX_HORIZON_S:g}] s, '
                             f'got {horizon_s!r}')
        return int(round(horizon / dt))

    def check_dense(self, name: str, x, *, kelvin: bool) -> np.ndarray:
        """:func:`~thermal_piml_ros.common.validation.check_dense` at this spacecraft's size."""
        return check_dense(name, x, self.n_dense, kelvin=kelvin)

    # ------------------------------------------------------------------ solving
    def solve(self, T0, Q, nodalization, horizon_s: float | None = None,
              layout: str = 'padded') -> np.ndarray:
        """Dense temperatures after the horizon; T0, Q: (N_d,) or (B, N_d), result the same."""
        T0 = self.check_dense('initial temperatures', T0, kelvin=True)
        Q = self.check_dense('loads', Q, kelvin=False)
        net = self.network(nodalization, layout)
        steps = self.n_steps(horizon_s)
        return self.solve_network(net, T0, Q, steps)

    def solve_network(self, net: Network, T0, Q, n_steps: int,
                      increment: bool = False) -> np.ndarray:
        """Down-sample, solve ``n_steps`` on ``net``, up-sample (see :func:`dense_output`)."""
        nod = net.nodalization
        T0c, Qc = coarse_inputs(self.sc, nod, T0, Q)
        self.check_stable(net, T0)
        # numpy arrays go straight into the jitted call (its C++ fast path transfers them;
        # jnp.asarray first would cost ~0.1 ms per array in Python dispatch)
        out = net.to_external(np.asarray(solver.rollout_jit(
            net.op, net.to_internal(T0c, fill=1.0), net.to_internal(Qc), n_steps)))
        return dense_output(self.sc, nod, T0, T0c, out, increment)

    def solve_orbit(self, T0, Q_seq, nodalization=None, segment_s: float | None = None):
        """
        Chained segments with loads Q_seq[k] (M, N_d) held ``segment_s`` each (fixed layout).

        Returns (M, N_d): dense temperatures at the end of each segment.
        """
        nod = self.sc.dense_nodalization if nodalization is None else tuple(nodalization)
        net = self.network(nod, 'fixed')
        T0 = self.check_dense('initial temperatures', T0, kelvin=True)
        Q_seq = self.check_dense('loads', Q_seq, kelvin=False)
        T0c, Qc = coarse_inputs(self.sc, nod, T0, Q_seq)
        self.check_stable(net, T0)
        out = solver.rollout_sequence_jit(net.op, net.to_internal(T0c, 1.0),
                                          net.to_internal(Qc), self.n_steps(segment_s))
        return dense_output(self.sc, nod, T0, T0c, net.to_external(np.asarray(out)))

    def warm_up(self, fixed=(), padded=()) -> float:
        """Compile the given fixed and padded nodalizations; returns seconds taken."""
        t = time.perf_counter()
        T0 = np.full(self.n_dense, DEFAULT_TEMPERATURE_K)
        Q = np.zeros(self.n_dense)
        for nod in fixed:
            self.solve(T0, Q, nod, horizon_s=self.sc.solver.dt, layout='fixed')
        for nod in padded:
            self.solve(T0, Q, nod, horizon_s=self.sc.solver.dt, layout='padded')
        return time.perf_counter() - t


def coarse_inputs(sc: Spacecraft, nod: tuple, T0, Q):
    """Down-sampled (T0_c, Q_c) of dense (..., N_d) arrays at ``nod`` (identity at dense)."""
    if nod == sc.dense_nodalization:
        return T0, Q
    return T0 @ temperature_downsampler(sc, nod).T, Q @ load_downsampler(sc, nod).T


def dense_output(sc: Spacecraft, nod: tuple, T0, T0c, Tc_end, increment: bool = False):
    """
    Dense prediction (..., N_d) from the coarse end state (external order).

    ``increment=False`` (the paper, HF/LF): ``U Tc_end``. ``increment=True`` (PIML):
    ``T0 + U (Tc_end - T0c)`` -- only the coarse model's *change* is up-sampled, so the
    fine structure of the initial field is kept instead of being smoothed away.
    Both are the identity at the dense mesh.

    The cubic spline of :func:`~thermal_piml_ros.physics.resampling.upsampler` overshoots
    between and beyond the coarse centres where the field is peaked (one corner heated:
    up to about 1 K at 3 nodes per dimension); from a field near 0 K that undershoot went
    below absolute zero (LF from 0 K gave down to -1.1 K). Values below 0 K are only that artefact,
    so the dense output is floored at 0 K.
    """
    if nod == sc.dense_nodalization:
        return Tc_end
    U = upsampler(sc, nod)
    out = T0 + (Tc_end - T0c) @ U.T if increment else Tc_end @ U.T
    return np.maximum(out, 0.0)


def surface_stats(sc: Spacecraft, T_dense) -> tuple:
    """Per-surface (min, max, mean) lists of a dense temperature vector (batch_surface_stats)."""
    mins, maxs, means = batch_surface_stats(sc, np.asarray(T_dense, float)[None])[0].tolist()
    return mins, maxs, means


def batch_surface_stats(sc: Spacecraft, T) -> np.ndarray:
    """
    Return the (M, 3, S) per-surface min / max / mean of dense states (M, N).

    The values of :func:`surface_stats` for many states at once (equal node areas within
    a surface: the plain mean).
    """
    off = sc.dense_offsets
    start, counts = off[:-1], np.diff(off)
    return np.stack([np.minimum.reduceat(T, start, axis=1), np.maximum.reduceat(T, start, axis=1),
                     np.add.reduceat(T, start, axis=1) / counts], axis=1)

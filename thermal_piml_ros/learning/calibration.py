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
Calibrating a spacecraft file from data: fit physical parameters through the solver.

The free parameters are named like the file's keys (``materials.main.emissivity``,
``conductors.bench_joint``, ``dissipation.optical_bench``); :func:`select_parameters`
expands globs and checks bounds. The objective is the 50 s sample error of the HF
model (the dense explicit solver, :mod:`thermal_piml_ros.physics`): for every sample
(T0, Q, T_target) and every observed node, ``HF(T0, Q; p)[node] - T_target[node]``.
:func:`calibrate` minimises its sum of squares with a trust-region Levenberg-Marquardt
(scipy ``least_squares``, ``method='trf'``) whose Jacobian is JAX forward-mode through
the whole rollout, on at most ``jacobian_samples`` samples; with more, :func:`refine`
then takes the cost and its reverse-mode gradient on every sample. Standard errors,
their correlation and :func:`identifiability` come from ``J^T J`` at the optimum
(Gauss-Newton approximation of the Hessian). See docs/calibration.md.

Absorptivity is not a free parameter: it scales the absorbed loads, which are data here
(the samples' Q), not something the solver computes.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import fnmatch
import math
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import least_squares

from thermal_piml_ros.common.jax_setup import configure_jax
from thermal_piml_ros.geometry.mesh import dense_mesh
from thermal_piml_ros.geometry.spacecraft import Spacecraft
from thermal_piml_ros.physics import explicit_solver as solver
from thermal_piml_ros.physics.network import (build_network, Couplings, couplings_table,
                                              material_table, MaterialTable, max_stable_dt,
                                              stability_rows)

FIT_MATERIAL_KEYS = ('emissivity', 'specific_heat', 'conductivity', 'density', 'thickness')
POSITIVE_KEYS = ('specific_heat', 'density', 'thickness')   # schema: > 0
MIN_FRACTION = 1e-3        # a strictly positive parameter's schema bound: >= 1e-3 x start
CHUNK = 64                 # samples per compiled residual / Jacobian evaluation
CHAIN_CHUNK = 8            # chained rollouts per compiled evaluation (rollout objective)
T_STABLE_K = 400.0         # stability of the explicit step is checked up to this
PENALTY_K = 1e3            # residual returned where a trial point is unstable


class CalibrationError(ValueError):
    """Bad calibration input or a fit that cannot be trusted (one line)."""


@dataclass(frozen=True)
class Parameter:
    name: str
    start: float
    lo: float
    hi: float


def parameter_values(sc: Spacecraft) -> dict:
    """Every fittable parameter of ``sc`` with its value, in a fixed order."""
    out = {}
    for m, mat in sc.materials.items():
        for k in FIT_MATERIAL_KEYS:
            out[f'materials.{m}.{k}'] = float(getattr(mat, k))
    for c in sc.conductors:
        out[f'conductors.{c.name}'] = float(c.conductance)
    for s in sc.surfaces:
        out[f'dissipation.{s.name}'] = float(sc.dissipation.get(s.name, 0.0))
    return out


def schema_bounds(name: str, start: float) -> tuple:
    key = name.rsplit('.', 1)[-1]
    if name.startswith('materials.') and key == 'emissivity':
        return 0.0, 1.0
    if name.startswith('materials.') and key in POSITIVE_KEYS:
        return MIN_FRACTION * start, math.inf
    return 0.0, math.inf


def _bound(text: str, item: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise CalibrationError(f'--free {item}: bound {text!r} is not a number') from None
    if math.isnan(x):
        raise CalibrationError(f'--free {item}: bound {text!r} is not a number')
    return x


def select_parameters(sc: Spacecraft, spec: str) -> list:
    """
    Parameters named by ``spec``: comma-separated globs, each optionally ``=LO:HI``.

    ``materials.*.emissivity,materials.main.thickness=0.005:0.02,conductors.*``. Bounds
    default to the schema's range; a given bound must hold the start value.
    """
    values = parameter_values(sc)
    items = [s.strip() for s in str(spec).split(',') if s.strip()]
    if not items:
        raise CalibrationError('--free: name at least one parameter')
    chosen = {}
    for item in items:
        pattern, _, rng = item.partition('=')
        pattern = pattern.strip()
        names = [n for n in values if fnmatch.fnmatchcase(n, pattern)]
        if not names:
            hint = ''
            if pattern.endswith('.absorptivity'):
                hint = ' (absorptivity scales the loads, which are data: not fitted)'
            raise CalibrationError(
                f'--free {pattern}: matches no numeric parameter{hint} (parameters: '
                f'materials.<material>.{{{",".join(FIT_MATERIAL_KEYS)}}}, '
                f'conductors.<name>, dissipation.<surface>)')
        for n in names:
            lo, hi = schema_bounds(n, values[n])
            if rng:
                parts = rng.split(':')
                if len(parts) != 2:
                    raise CalibrationError(f'--free {item}: bounds must be LO:HI')
                lo = _bound(parts[0], item) if parts[0].strip() else lo
                hi = _bound(parts[1], item) if parts[1].strip() else hi
                s_lo, s_hi = schema_bounds(n, values[n])
                if lo < s_lo or hi > s_hi:
                    raise CalibrationError(f'--free {item}: bounds [{lo:g}, {hi:g}] leave the '
                                           f'schema range of {n} [{s_lo:g}, {s_hi:g}]')
            if not lo < hi:
                raise CalibrationError(f'--free {item}: empty bounds [{lo:g}, {hi:g}]')
            if not lo <= values[n] <= hi:
                raise CalibrationError(f'--free {item}: bounds [{lo:g}, {hi:g}] exclude the '
                                       f'start value {n} = {values[n]:g}')
            chosen[n] = Parameter(n, values[n], lo, hi)
    return list(chosen.values())


def with_parameters(sc: Spacecraft, values: dict) -> Spacecraft:
    """``sc`` with parameter values replaced (names as :func:`parameter_values`)."""
    mats = {m: dict(dataclasses.asdict(mat)) for m, mat in sc.materials.items()}
    conductors = {c.name: c for c in sc.conductors}
    dissipation = dict(sc.dissipation)
    for name, v in values.items():
        kind, _, rest = name.partition('.')
        if kind == 'materials':
            m, k = rest.rsplit('.', 1)
            mats[m][k] = float(v)
        elif kind == 'conductors':
            conductors[rest] = dataclasses.replace(conductors[rest], conductance=float(v))
        else:
            dissipation[rest] = float(v)
    materials = {m: type(sc.materials[m])(**d) for m, d in mats.items()}
    return dataclasses.replace(sc, materials=materials,
                               conductors=tuple(conductors[c.name] for c in sc.conductors),
                               dissipation=dissipation)


# ----------------------------------------------------------------------------- data

class _Samples:
    """Arrays with the samples on axis 0 (T0, Q, T_target, observed): len and subsets."""

    def __len__(self) -> int:
        return len(self.T0)

    def subset(self, idx):
        return dataclasses.replace(self, **{f.name: getattr(self, f.name)[idx]
                                            for f in dataclasses.fields(self)
                                            if getattr(self, f.name) is not None})


@dataclass
class FitData(_Samples):
    """
    Samples for the fit: T0, Q (S, N_d), T_target (S, N_d) and ``observed`` (S, N_d).

    ``observed`` is True where a target value was measured (all True for full-field data).
    ``group`` (S,): optional labels of independent units (the export or orbit of each
    sample) for the cluster-robust standard errors; None: every sample is its own unit.
    """

    T0: np.ndarray
    Q: np.ndarray
    T_target: np.ndarray
    observed: np.ndarray
    group: np.ndarray | None = None


def fill_unobserved(sc: Spacecraft, T: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """
    Return (S, N) temperatures with unobserved nodes set to their nearest observed node.

    An observed node on the same surface is preferred, so a sparse recording still gives
    the solver a whole initial field.
    """
    mesh = dense_mesh(sc)
    out = np.array(T, float)
    obs = np.asarray(observed, bool)
    for k in range(len(out)):
        have = np.flatnonzero(obs[k])
        if len(have) == 0:
            raise CalibrationError('a sample observes no node')
        miss = np.flatnonzero(~obs[k])
        if not len(miss):
            continue
        d = np.linalg.norm(mesh.positions[miss, None, :] - mesh.positions[None, have, :],
                           axis=2)
        d += 1e3 * (mesh.surface_of[miss, None] != mesh.surface_of[None, have])
        out[k, miss] = out[k, have[np.argmin(d, axis=1)]]
    return out


@dataclass
class ChainData(_Samples):
    """
    Chained rollouts for the ``rollout`` objective: C chains of W segments of one horizon.

    Chain c starts from T0[c] (C, N_d); segment k holds loads Q[c, k] (C, W, N_d) and ends
    at T_target[c, k], measured where ``observed[c, k]``; padded segments observe nothing.
    """

    T0: np.ndarray
    Q: np.ndarray
    T_target: np.ndarray
    observed: np.ndarray

    def flat(self) -> FitData:
        """
        Return the segments as (C W) samples.

        T0 is not each segment's start: use only the targets and the mask, e.g. for
        :func:`errors`.
        """
        n = self.T0.shape[-1]
        return FitData(np.repeat(self.T0, self.Q.shape[1], axis=0), self.Q.reshape(-1, n),
                       self.T_target.reshape(-1, n), self.observed.reshape(-1, n))


def chain_samples(data: FitData, orbit, time_s, horizon_s: float,
                  segments: int | None = None) -> ChainData:
    """
    Return the chains of the samples that follow each other.

    Same orbit, each starting where the previous one ends (``time_s`` one horizon apart). A
    chain starts from its first sample's T0; ``segments`` splits every chain into windows of
    at most that many segments (None: each chain whole, e.g. an export). Shorter windows are
    padded with unobserved segments.
    """
    orbit, t = np.asarray(orbit), np.asarray(time_s, float)
    order = np.lexsort((t, orbit))
    runs, cur = [], [order[0]] if len(order) else []
    for a, b in zip(order[:-1], order[1:]):
        if orbit[a] == orbit[b] and abs(t[b] - t[a] - horizon_s) <= 1e-6 * max(1.0, horizon_s):
            cur.append(b)
        else:
            runs.append(cur)
            cur = [b]
    if cur:
        runs.append(cur)
    if segments is not None:
        if segments < 1:
            raise CalibrationError(f'rollout segments must be >= 1, got {segments}')
        runs = [r[a:a + segments] for r in runs for a in range(0, len(r), segments)]
    runs = [r for r in runs if len(r) >= 2]
    if not runs:
        raise CalibrationError('rollout objective: no two samples follow each other (same '
                               f'orbit, {horizon_s:g} s apart)')
    W = max(len(r) for r in runs)
    n = data.T0.shape[1]
    Q = np.zeros((len(runs), W, n))
    Tt = np.zeros((len(runs), W, n))
    obs = np.zeros((len(runs), W, n), bool)
    for c, r in enumerate(runs):
        Q[c, :len(r)] = data.Q[r]
        Tt[c, :len(r)] = data.T_target[r]
        obs[c, :len(r)] = data.observed[r]
        Q[c, len(r):] = data.Q[r[-1]]
    return ChainData(data.T0[[r[0] for r in runs]], Q, Tt, obs)


# ----------------------------------------------------------------------------- the model

OBJECTIVES = ('sample', 'rollout', 'both')


class Objective:
    """
    Residuals r(x) of scaled parameters x = value / scale, with a JAX forward-mode Jacobian.

    r is HF minus data at observed nodes, in K.

    ``objective``: 'sample' (the 50 s sample error of ``data``), 'rollout' (the error at
    the end of every segment of the chained rollouts ``chains``: long-term drift) or
    'both' (the two residual vectors, one after the other).
    """

    def __init__(self, sc: Spacecraft, params: list, view_factors, data: FitData,
                 n_steps: int | None = None, *, objective: str = 'sample',
                 chains: ChainData | None = None):
        configure_jax()
        if objective not in OBJECTIVES:
            raise CalibrationError(f'objective must be one of {", ".join(OBJECTIVES)}, got '
                                   f'{objective!r}')
        if objective != 'sample' and (chains is None or not len(chains)):
            raise CalibrationError(f'objective {objective}: no chained rollouts in the data')
        self.objective = objective
        self.chains = chains if objective != 'sample' else None
        free_dissipation = {p.name: p.start for p in params if p.name.startswith('dissipation.')}
        if free_dissipation:     # a surface without dissipation in the file gets an explicit 0
            sc = with_parameters(sc, free_dissipation)
        self.sc, self.params, self.data = sc, params, data
        self.view_factors = tuple(np.asarray(v, float) for v in view_factors)
        self.scale = np.array([p.start if p.start != 0 else 1.0 for p in params])
        self.n_steps = sc.solver.n_steps if n_steps is None else int(n_steps)
        self.mats0 = material_table(sc)
        self.cpl0 = couplings_table(sc)
        mat_names = list(sc.materials)
        surf_names = sc.surface_names
        self._slots = []
        for p in params:
            kind, _, rest = p.name.partition('.')
            if kind == 'materials':
                m, k = rest.rsplit('.', 1)
                self._slots.append(('m', k, mat_names.index(m)))
            elif kind == 'conductors':
                self._slots.append(('c', 'conductance', sc.conductor_index(rest)))
            else:
                self._slots.append(('d', 'dissipation', surf_names.index(rest)))
        net = build_network(sc, sc.dense_nodalization, self.view_factors, compress=True)
        self.perm, self.inv_perm = net.perm, net.inv_perm
        # Tangent groups of the Jacobian: emissivities change the radiation matrix, the
        # others do not. Differentiating each group on its own keeps the radiation
        # matrix's tangent (a dense (Nc, Nc) product per tangent and step) to the
        # emissivity columns; the other columns see it as a constant.
        rad = [k for k, sl in enumerate(self._slots) if sl[:2] == ('m', 'emissivity')]
        self.tangent_groups = tuple(tuple(g) for g in
                                    (rad, [k for k in range(len(params)) if k not in rad]) if g)
        self._order = np.argsort(np.concatenate(self.tangent_groups))
        self._res = jax.jit(self._chunk_residual)
        self._jac = jax.jit(self._chunk_jacobian)
        self._vjp = jax.jit(self._chunk_vjp)

    # parameters -> tables
    def tables(self, x, xp):
        return self._tables_of(list(xp.asarray(x) * self.scale), xp)

    def _tables_of(self, values, xp):
        """Material and coupling tables with slot k set to ``values[k]`` (file units)."""
        mats = {f: xp.asarray(getattr(self.mats0, f)) for f in MaterialTable._fields}
        cpl = {f: xp.asarray(getattr(self.cpl0, f)) for f in Couplings._fields}
        for k, (kind, field, idx) in enumerate(self._slots):
            target = mats if kind == 'm' else cpl
            arr = target[field]
            target[field] = arr.at[idx].set(values[k]) if xp is jnp else \
                np.where(np.arange(len(arr)) == idx, values[k], arr)
        return MaterialTable(**mats), Couplings(**cpl)

    def network(self, x, xp=np):
        return self._network_of(self.tables(x, xp), xp)

    def _network_of(self, tables, xp):
        mats, cpl = tables
        return build_network(self.sc, self.sc.dense_nodalization, self.view_factors,
                             materials=mats, couplings=cpl, compress=True, xp=xp)

    def stable(self, x) -> bool:
        net = self.network(np.asarray(x, float))
        return self.sc.solver.dt <= max_stable_dt(stability_rows(net.op), T_STABLE_K)

    def _residual_of(self, values, T0, Q, T_target, weight):
        op = self._network_of(self._tables_of(values, jnp), jnp).op
        if Q.ndim == 3:         # chains (C, W, N): the end of every segment
            T = solver.rollout_chains(op, T0[:, self.perm], Q[..., self.perm], self.n_steps)
        else:
            T = solver.rollout(op, T0[:, self.perm], Q[:, self.perm], self.n_steps)
        return ((T[..., self.inv_perm] - T_target) * weight).ravel()

    def _chunk_residual(self, x, T0, Q, T_target, weight):
        return self._residual_of(list(x * self.scale), T0, Q, T_target, weight)

    def _chunk_vjp(self, x, T0, Q, T_target, weight, cotangent):
        """Return ``cotangent @ d residual / dx`` (p,) in reverse mode: one backward pass."""
        _, pullback = jax.vjp(lambda x: self._chunk_residual(x, T0, Q, T_target, weight), x)
        return pullback(cotangent)[0]

    def _chunk_jacobian(self, x, T0, Q, T_target, weight):
        """
        Return d residual / dx (rows, p) in forward mode: a group's tangents in one rollout.

        ``jacfwd`` vmaps the tangents, so every step's products serve the group's tangents x
        the chunk's samples; the parameters outside the group enter as constants, so their
        tangents are structurally zero and cost nothing.
        """
        blocks = []
        for group in self.tangent_groups:
            def f(xg, group=group):
                values = [x[k] * self.scale[k] for k in range(len(self.params))]
                for i, k in enumerate(group):
                    values[k] = xg[i] * self.scale[k]
                return self._residual_of(values, T0, Q, T_target, weight)
            blocks.append(jax.jacfwd(f)(x[np.array(group)]))
        return jnp.concatenate(blocks, axis=1)[:, self._order]

    @staticmethod
    def _chunks(data, size: int = CHUNK):
        """
        Yield (n_real, (T0, Q, T_target, weight)) of ``size`` samples or chains each.

        The last is padded by repeating its last entry with weight 0.
        """
        for a in range(0, len(data), size):
            b = min(len(data), a + size)
            pad = size - (b - a)
            sl = [np.concatenate([x[a:b], np.repeat(x[b - 1:b], pad, axis=0)])
                  for x in (data.T0, data.Q, data.T_target)]
            w = np.concatenate([data.observed[a:b], np.zeros((pad,) + data.observed.shape[1:],
                                                             bool)]).astype(float)
            yield b - a, (*sl, w)

    @staticmethod
    def _keep(n_real: int, w):
        return np.flatnonzero(w[:n_real].ravel() > 0)

    def _parts(self, samples=None):
        """
        Return the (data, chunk size) pairs whose residuals make up r(x).

        ``samples``: indices of the samples (of ``data``) to take; the chains are always
        taken whole.
        """
        parts = []
        if self.objective in ('sample', 'both'):
            parts.append((self.data if samples is None else self.data.subset(samples), CHUNK))
        if self.chains is not None:
            parts.append((self.chains, CHAIN_CHUNK))
        return parts

    def row_units(self, samples=None) -> tuple:
        """
        Return (unit of every residual row, row weights, units each subset unit stands for).

        Rows as :meth:`residuals`. A unit is an independent part of the data for the
        cluster-robust covariance (:func:`cluster_covariance`): the sample's ``group`` (its
        export or orbit) when the data have two or more groups (:attr:`grouped`), else the
        sample itself; every chain is a unit of its own. ``copies[u]``: how many units of
        all the samples unit ``u`` of the subset ``samples`` stands for (groups: 1, the
        subset holds some of each; samples: all samples / subset samples). Also returns
        per row the weight that scales a subset group's rows to the whole group (its
        samples / its subset samples).
        """
        labels, weights, copies = [], [], []
        if self.objective in ('sample', 'both'):
            data = self.data if samples is None else self.data.subset(samples)
            per = data.observed.sum(axis=1)
            if self.grouped:
                groups, unit = np.unique(data.group, return_inverse=True)
                n_all = np.array([np.sum(self.data.group == g) for g in groups])
                n_sub = np.bincount(unit, minlength=len(groups))
                labels.append(np.repeat(unit, per))
                weights.append(np.repeat((n_all / n_sub)[unit], per))
                copies.append(np.ones(len(groups)))
            else:
                labels.append(np.repeat(np.arange(len(data)), per))
                weights.append(np.ones(int(per.sum())))
                copies.append(np.full(len(data), len(self.data) / max(1, len(data))))
        if self.chains is not None:
            per = self.chains.observed.reshape(len(self.chains), -1).sum(axis=1)
            start = int(sum(len(c) for c in copies))
            labels.append(start + np.repeat(np.arange(len(self.chains)), per))
            weights.append(np.ones(int(per.sum())))
            copies.append(np.ones(len(self.chains)))
        return (np.concatenate(labels).astype(int), np.concatenate(weights),
                np.concatenate(copies))

    @property
    def grouped(self) -> bool:
        """Whether the samples' units are their groups (at least two groups), not samples."""
        return self.data.group is not None and len(np.unique(self.data.group)) > 1

    def n_residuals(self, samples=None) -> int:
        return int(sum(d.observed.sum() for d, _ in self._parts(samples)))

    def n_sample_residuals(self, samples=None) -> int:
        """Return how many of the residuals are the samples' (the first ones; the rest: chains)."""
        if self.objective == 'rollout':
            return 0
        return int((self.data if samples is None else self.data.subset(samples)).observed.sum())

    def predict(self, x, data: FitData | None = None) -> np.ndarray:
        """(S, N) HF predictions at parameters x (all nodes)."""
        data = self.data if data is None else data
        full = FitData(data.T0, data.Q, data.T0, np.ones_like(data.observed))
        out = []
        for n, (T0, Q, Tt, w) in self._chunks(full):
            r = np.asarray(self._res(jnp.asarray(x, float), T0, Q, T0, np.ones_like(w)))
            out.append(r.reshape(CHUNK, -1)[:n] + T0[:n])
        return np.concatenate(out)

    def predict_chains(self, x, chains: ChainData) -> np.ndarray:
        """(C, W, N) HF temperatures at the end of every segment of ``chains``."""
        out = []
        zero = np.zeros_like(chains.Q)
        full = ChainData(chains.T0, chains.Q, zero, np.ones_like(chains.observed))
        for n, (T0, Q, Tt, w) in self._chunks(full, CHAIN_CHUNK):
            r = np.asarray(self._res(jnp.asarray(x, float), T0, Q, Tt, w))
            out.append(r.reshape(Q.shape)[:n])
        return np.concatenate(out)

    def residuals(self, x, samples=None) -> np.ndarray:
        """Return r(x) at the observed values (of ``samples`` only, if given), then the chains'."""
        if not self.stable(x):
            return np.full(self.n_residuals(samples), PENALTY_K)
        out = []
        for data, size in self._parts(samples):
            for n, (T0, Q, Tt, w) in self._chunks(data, size):
                r = np.asarray(self._res(jnp.asarray(x, float), T0, Q, Tt, w))
                out.append(r[self._keep(n, w)])
        r = np.concatenate(out)
        return np.where(np.isfinite(r), r, PENALTY_K)

    def jacobian(self, x, samples=None) -> np.ndarray:
        """Return dr/dx (rows as :meth:`residuals` with the same ``samples``), forward mode."""
        out = []
        for data, size in self._parts(samples):
            for n, (T0, Q, Tt, w) in self._chunks(data, size):
                J = np.asarray(self._jac(jnp.asarray(x, float), T0, Q, Tt, w))
                out.append(J[self._keep(n, w)])
        return np.concatenate(out)

    def gradient(self, x, u) -> np.ndarray:
        """
        Return ``J(x)^T u`` (p,) over every residual, in reverse mode (one VJP per chunk).

        ``u`` is laid out like :meth:`residuals` (all samples, then the chains); it costs a
        few forward passes, not the ``1 + p`` of a Jacobian.
        """
        u = np.asarray(u, float)
        g, at = np.zeros(len(self.params)), 0
        for data, size in self._parts():
            for n, (T0, Q, Tt, w) in self._chunks(data, size):
                keep = self._keep(n, w)
                cot = np.zeros(w.size)
                cot[keep] = u[at:at + len(keep)]
                at += len(keep)
                g += np.asarray(self._vjp(jnp.asarray(x, float), T0, Q, Tt, w, cot))
        if at != len(u):
            raise ValueError(f'gradient: {len(u)} residual weights, the objective has {at}')
        return g


# ----------------------------------------------------------------------------- errors

def errors(sc: Spacecraft, pred: np.ndarray, data: FitData) -> dict:
    """MAE and RMSE (K) over the observed values, overall and per surface."""
    err = np.where(data.observed, pred - data.T_target, np.nan)
    out = {'mae_K': float(np.nanmean(np.abs(err))),
           'rmse_K': float(np.sqrt(np.nanmean(err ** 2))), 'by_surface': {}}
    for s, sl in zip(sc.surfaces, sc.dense_slices()):
        e = err[:, sl]
        if np.isfinite(e).any():
            out['by_surface'][s.name] = {'mae_K': float(np.nanmean(np.abs(e))),
                                         'rmse_K': float(np.sqrt(np.nanmean(e ** 2)))}
    return out


# ----------------------------------------------------------------------------- identifiability

IDENTIFY_FRACTION = 0.03   # identifiable: the data pin the parameter within 3 % of its value


def schur_curvature(H: np.ndarray) -> np.ndarray:
    """
    Return each parameter's curvature with the others re-optimised: H_ii - H_io H_oo^+ H_oi.

    The Schur complement of the Gauss-Newton matrix ``H`` (p, p): moving parameter i by
    ``d`` and re-fitting the others raises the sum of squares by ``s_i d^2``. A parameter
    the data do not depend on (or one that another parameter fully replaces) gets 0.
    """
    H = np.asarray(H, float)
    p = len(H)
    out = np.zeros(p)
    for i in range(p):
        o = np.delete(np.arange(p), i)
        h = H[o, i]
        out[i] = H[i, i] - (h @ np.linalg.pinv(H[np.ix_(o, o)]) @ h if p > 1 else 0.0)
    return np.clip(out, 0.0, None)


def cluster_covariance(J: np.ndarray, r: np.ndarray, unit: np.ndarray, weight: np.ndarray,
                       copies: np.ndarray) -> tuple:
    """
    Return (covariance (p, p) of the fitted scaled parameters, number of units G).

    The cluster-robust ("sandwich") covariance of least squares, which holds when the
    model is wrong (White 1982) and the residuals are correlated inside a unit (Liang and
    Zeger 1986): ``cov = G / (G - 1) H^+ B H^+`` with ``H = sum_rows w J^T J`` and
    ``B = sum_units c_u g_u g_u^T``, ``g_u = sum_(rows of u) w J^T r``, where ``c_u`` is
    ``copies`` of the row's unit and H's rows are weighted ``c_u w`` too. ``unit``:
    every row's unit (0..U-1), ``weight``: the rows' weights ``w``, ``copies``: how many
    units of all the data each unit stands for (:meth:`Objective.row_units`).
    """
    J, r = np.asarray(J, float), np.asarray(r, float)
    unit, copies = np.asarray(unit, int), np.asarray(copies, float)
    wJ = J * np.asarray(weight, float)[:, None]
    H = J.T @ (wJ * copies[unit][:, None])
    g = np.zeros((len(copies), J.shape[1]))
    np.add.at(g, unit, wJ * r[:, None])
    B = (g * copies[:, None]).T @ g
    G = float(copies.sum())
    Hp = np.linalg.pinv(H)
    return (G / (G - 1.0) if G > 1 else math.inf) * Hp @ B @ Hp, G


def identifiability(H: np.ndarray, sum_sq: float, x: np.ndarray, scale: np.ndarray, *,
                    robust_cov: np.ndarray, units: float, stderr: np.ndarray,
                    fraction: float = IDENTIFY_FRACTION) -> list:
    """
    Return per parameter ``{identifiable, robust_stderr, ci95, error_bound, rms_increase}``.

    ``H``: Gauss-Newton matrix ``J^T J`` of the scaled parameters over all m residuals,
    ``sum_sq``: ``|r|^2`` after the fit, ``x``: the fitted scaled parameters (values =
    ``x * scale``), ``robust_cov`` and ``units``: :func:`cluster_covariance`, ``stderr``:
    the conventional standard errors (file units). With ``s_i`` the curvature of
    :func:`schur_curvature`:

    * ``robust_stderr`` (file units): the cluster-robust standard error, the spread of the
      fitted value from one set of independent units (exports, orbits) to another;
      ``ci95``: the two-sided 95 % half-width, Student's t with ``units - 1`` degrees of
      freedom times the larger of ``robust_stderr`` and ``stderr`` (with few units the
      robust one can come out too small; Angrist and Pischke 2009, section 8.1).
    * ``identifiable``: the data depend on the parameter (``s_i > 0``) and pin it to
      within ``fraction`` of its value: ``ci95 <= fraction |fitted|``.
    * ``rms_increase``: how much a relative error ``fraction`` of parameter i (the others
      re-optimised) raises the fit RMS, as a fraction of the RMS after the fit:
      ``sqrt(1 + s_i (fraction x_i)^2 / |r|^2) - 1``.
    * ``error_bound`` (file units): the worst case of a model-form bias, the largest shift
      of parameter i that a residual as large as the after-fit one could cause if it lay
      entirely along the parameter's direction, ``|r| / sqrt(s_i)`` (Cauchy-Schwarz on
      ``dx = -H^-1 J^T r``). A bias shared by every unit is in neither ``ci95`` nor the
      data; this bounds it. See docs/calibration.md, "Identifiability".
    """
    from scipy.stats import t as student_t
    s = schur_curvature(H)
    x, scale = np.asarray(x, float), np.asarray(scale, float)
    size = np.abs(scale)
    robust_se = interval_stderr(np.zeros(len(x)), robust_cov) * size
    wide = interval_stderr(np.asarray(stderr, float) / size, robust_cov) * size
    t95 = float(student_t.ppf(0.975, units - 1.0)) if units > 1 else math.inf
    out = []
    for i in range(len(x)):
        d = fraction * abs(x[i])
        gain = s[i] * d * d
        rise = math.sqrt(1.0 + gain / sum_sq) - 1.0 if sum_sq > 0 else math.inf
        bound = math.sqrt(sum_sq / s[i]) * abs(scale[i]) if s[i] > 0 else math.inf
        se = float(robust_se[i])
        ci = (t95 * wide[i] if wide[i] > 0 else 0.0) if s[i] > 0 else math.inf
        ok = bool(s[i] > 0 and gain > 0 and ci <= fraction * abs(x[i] * scale[i]))
        out.append({'identifiable': ok, 'robust_stderr': se, 'ci95': ci,
                    'error_bound': bound, 'rms_increase': rise if gain > 0 else 0.0})
    return out


# ----------------------------------------------------------------------------- the fit

@dataclass
class CalibrationResult:
    params: list
    fitted: np.ndarray
    stderr: np.ndarray
    correlation: np.ndarray
    iterations: int
    seconds: float
    status: str
    fit_before: dict
    fit_after: dict
    heldout_before: dict | None
    heldout_after: dict | None
    objective: str = 'sample'
    rollout: dict | None = None       # {'fit'|'heldout': {'before', 'after'}} of the chains
    samples_fitted: int | None = None  # fitting samples the optimizer saw (fit_samples)
    identifiability: list | None = None  # per parameter, :func:`identifiability`
    jacobian_samples: int | None = None  # samples of each Jacobian (fewer than it saw)
    residual_rms_K: float | None = None  # RMS of the residuals the optimizer saw, after
    units: float | None = None         # independent units of the robust covariance
    unit_kind: str | None = None       # what a unit is: 'group' (export / orbit) or 'sample'

    def values(self) -> dict:
        return {p.name: float(v) for p, v in zip(self.params, self.fitted)}

    def report(self) -> dict:
        """Return the JSON report, with the keys as the issue lists them."""
        ident = self.identifiability or [{}] * len(self.params)
        out = {
            'parameters': {p.name: {'start': p.start, 'fitted': float(v), 'stderr': float(e),
                                    **_finite(idf)}
                           for p, v, e, idf in zip(self.params, self.fitted, self.stderr,
                                                   ident)},
            'fit': {'before': self.fit_before, 'after': self.fit_after},
            'heldout': {'before': self.heldout_before, 'after': self.heldout_after},
            'iterations': int(self.iterations), 'seconds': round(float(self.seconds), 3),
            'stopped': self.status}
        if self.samples_fitted is not None:     # the optimizer saw a subset (fit_samples)
            out['fit']['samples_fitted'] = int(self.samples_fitted)
        if self.jacobian_samples is not None:   # Gauss-Newton matrix from a subset
            out['fit']['jacobian_samples'] = int(self.jacobian_samples)
        if self.identifiability is not None:
            out['identifiability'] = {
                'fraction': IDENTIFY_FRACTION, 'residual_rms_K': self.residual_rms_K,
                'units': self.units, 'unit': self.unit_kind,
                'criterion': 'identifiable when the data depend on it and ci95 = t(0.975, '
                             'units - 1) x max(robust_stderr, stderr) <= fraction x '
                             '|fitted|; '
                             'robust_stderr: cluster-robust (sandwich) standard error over '
                             'the independent units; error_bound = |r| / sqrt(Schur '
                             'complement of J^T J): the worst-case model-form bias'}
        if self.objective != 'sample':
            out['objective'] = self.objective
            out['rollout'] = self.rollout
        return out


def _finite(d: dict) -> dict:
    """Return ``d`` with infinite floats as None (JSON has no infinity)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in d.items()}


LOSSES = ('linear', 'soft_l1')
JACOBIAN_SAMPLES = 64      # default: samples per Jacobian (Gauss-Newton matrix)
MAX_TRIALS = 10            # damped trial steps per Jacobian in the refinement
STOP_STDERRS = 0.1         # stop: the next step is below this x every standard error
BOUND_TOL = 1e-6           # a scaled parameter this near its bound (relative) is on it


def loss_cost(r: np.ndarray, loss: str, f_scale: float) -> float:
    """Return scipy least_squares' cost of residuals r: 0.5 sum rho((r / f)^2) f^2."""
    z = (np.asarray(r, float) / f_scale) ** 2
    rho = z if loss == 'linear' else 2.0 * (np.sqrt(1.0 + z) - 1.0)
    return float(0.5 * f_scale ** 2 * rho.sum())


def loss_weights(r: np.ndarray, loss: str, f_scale: float) -> np.ndarray:
    """Return rho'((r / f)^2): each residual's weight in the gradient and the Hessian."""
    r = np.asarray(r, float)
    if loss == 'linear':
        return np.ones_like(r)
    return 1.0 / np.sqrt(1.0 + (r / f_scale) ** 2)


def spread_subset(n: int, k: int | None) -> np.ndarray:
    """Return the indices of at most ``k`` of ``n`` samples, evenly spread (all when k is None)."""
    if k is None or k >= n:
        return np.arange(n)
    if k < 1:
        raise CalibrationError(f'fit samples must be >= 1, got {k}')
    return np.unique(np.round(np.linspace(0, n - 1, k)).astype(int))


def jacobian_subset(n: int, k: int) -> np.ndarray:
    """Return every ``ceil(n / k)``-th of ``n`` samples: at most ``k``, spread over all."""
    return np.arange(0, n, -(-n // k))


def _row_scale(obj: Objective, samples, n_rows: int) -> np.ndarray:
    """Return every row's scale: the sample rows stand for all samples, the chains' are whole."""
    rows = np.ones(n_rows)
    ns = obj.n_sample_residuals(samples)
    if ns:
        rows[:ns] = obj.n_sample_residuals() / ns
    return rows


def gauss_newton(obj: Objective, samples, J: np.ndarray, x, loss: str = 'linear',
                 f_scale: float = 1.0, r: np.ndarray | None = None) -> tuple:
    """
    Return (H, H_plain): the Gauss-Newton matrix of the Jacobian ``J`` of ``samples`` at ``x``.

    The sample rows are scaled by (all sample residuals / the subset's), so H stands for
    every sample; the chains' rows are whole. ``H`` has the loss weights (for the step),
    ``H_plain`` not (for the standard errors and identifiability). ``r``: the residuals
    of ``samples`` at ``x`` when known (the loss weights need them).
    """
    rows = _row_scale(obj, samples, len(J))
    if loss != 'linear' and r is None:
        r = obj.residuals(x, samples)
    w = rows if loss == 'linear' else rows * loss_weights(r, loss, f_scale)
    return J.T @ (J * w[:, None]), J.T @ (J * rows[:, None])


def standard_errors(obj: Objective, samples, J: np.ndarray, x, r: np.ndarray, *,
                    loss: str = 'linear', f_scale: float = 1.0,
                    sum_sq: float | None = None, n_rows: int | None = None) -> tuple:
    """
    Return (H_plain, covariance, robust covariance, units) of the scaled parameters at ``x``.

    ``J`` and ``r``: the Jacobian and the residuals of ``samples`` (None: all) at ``x``.
    ``covariance``: the conventional one, ``s^2 H^+`` with ``s^2 = sum_sq / (n_rows - p)``
    (default: of ``r``); the robust covariance and the number of independent units:
    :func:`cluster_covariance` over :meth:`Objective.row_units`, with the loss weights for
    an M-estimator.
    """
    H = gauss_newton(obj, samples, J, x)[1]
    sum_sq = float(r @ r) if sum_sq is None else sum_sq
    m, p = (len(r) if n_rows is None else n_rows), J.shape[1]
    cov = sum_sq / max(1, m - p) * np.linalg.pinv(H)
    unit, row_w, copies = obj.row_units(samples)
    if loss != 'linear':
        row_w = row_w * loss_weights(r, loss, f_scale)
    robust_cov, units = cluster_covariance(J, r, unit, row_w, copies)
    return H, cov, robust_cov, units


def stderr_of(cov: np.ndarray) -> np.ndarray:
    """Return the standard errors of a covariance (its diagonal's square root, >= 0)."""
    return np.sqrt(np.clip(np.diag(np.asarray(cov, float)), 0.0, None))


def interval_stderr(stderr: np.ndarray, robust_cov: np.ndarray) -> np.ndarray:
    """
    Return the standard error of the 95 % interval: max(robust, conventional), per parameter.

    ``stderr``: the conventional standard errors; a robust variance that is not finite
    gives infinity. :func:`identifiability`'s ``ci95`` and :func:`step_in_stderrs` use it.
    """
    var = np.clip(np.diag(np.asarray(robust_cov, float)), 0.0, None)
    return np.maximum(np.sqrt(np.where(np.isfinite(var), var, np.inf)), stderr)


def bounded_step(H: np.ndarray, g: np.ndarray, x, lo, hi,
                 damping: np.ndarray | None = None) -> np.ndarray:
    """
    Return the Gauss-Newton step ``-(H + damping)^+ g`` inside the bounds [lo, hi].

    A parameter on a bound (within ``BOUND_TOL``) whose step points outwards stays there,
    and the others' step is solved without it (projected Newton, Bertsekas 1982); a step
    clipped afterwards would still carry the others' compensation for the move the bound
    stopped. What is left is clipped to the bounds.
    """
    x, g = np.asarray(x, float), np.asarray(g, float)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    A = np.asarray(H, float) if damping is None else np.asarray(H, float) + damping
    near_lo = x - lo <= BOUND_TOL * np.maximum(1.0, np.abs(np.where(np.isfinite(lo), lo, 0)))
    near_hi = hi - x <= BOUND_TOL * np.maximum(1.0, np.abs(np.where(np.isfinite(hi), hi, 0)))
    free = ~((near_lo & (g > 0)) | (near_hi & (g < 0)))
    while True:             # each pass fixes at least one more parameter, or ends
        d = np.zeros_like(x)
        if free.any():
            d[free] = np.linalg.lstsq(A[np.ix_(free, free)], -g[free], rcond=None)[0]
        out = free & ((near_lo & (d < 0)) | (near_hi & (d > 0)))
        if not out.any():
            return np.clip(x + d, lo, hi) - x
        free &= ~out


def step_in_stderrs(H: np.ndarray, g: np.ndarray, x, lo, hi, se: np.ndarray) -> float:
    """
    Return how far the Gauss-Newton step goes, in standard errors: ``max_i |d_i| / se_i``.

    ``d``: the undamped :func:`bounded_step`. ``se``: each scaled parameter's standard
    error (:func:`interval_stderr`); below ``STOP_STDERRS`` the optimum is nearer than any
    parameter's statistical uncertainty, so more iterations cannot change what the fit
    says.
    """
    d = bounded_step(H, g, x, lo, hi)
    return float(np.max(np.abs(d) / np.maximum(se, 1e-300)))


def bfgs_update(H: np.ndarray, step: np.ndarray, dg: np.ndarray) -> np.ndarray:
    """
    Return ``H`` after a damped BFGS update with the step and its gradient change ``dg``.

    Powell's damping keeps ``H`` positive definite where ``step . dg`` is too small.
    """
    Hs = H @ step
    sHs = float(step @ Hs)
    if not sHs > 0:
        return H
    sy = float(step @ dg)
    if sy < 0.2 * sHs:
        theta = 0.8 * sHs / (sHs - sy)
        dg = theta * dg + (1.0 - theta) * Hs
        sy = float(step @ dg)
    return H - np.outer(Hs, Hs) / sHs + np.outer(dg, dg) / sy


def refine(obj: Objective, x, lo, hi, H, *, loss: str, f_scale: float,
           max_iterations: int, tolerance: float, on_iteration=None,
           se: np.ndarray | None = None, stop_stderrs: float = STOP_STDERRS,
           r: np.ndarray | None = None) -> tuple:
    """
    Minimise the cost over every sample, from ``x`` and a Gauss-Newton matrix of a subset.

    Levenberg-Marquardt on all of ``obj``'s samples: each iteration takes the cost and its
    gradient ``J^T r`` on every sample (one reverse-mode pass per chunk,
    :meth:`Objective.gradient`), and solves ``(H + lam diag H) d = -g`` for a step inside
    the bounds [lo, hi], with the parameters a bound holds fixed (:func:`bounded_step`).
    A step is taken only when the cost on all samples falls.
    ``H`` starts as the Gauss-Newton matrix of a subset (:func:`gauss_newton`, scaled to
    all samples) and is corrected after each step by a BFGS update from the change of the
    full gradient, so it learns the curvature of all samples along the steps taken (a
    subsampled Hessian, Byrd et al. 2011, with secant corrections). The fixed point is the
    optimum of all samples; ``H`` only sets the route. Stops when the next Gauss-Newton
    step moves no parameter by more than ``stop_stderrs`` of its standard error ``se``
    (:func:`step_in_stderrs`; scaled units, None: not checked), when the predicted
    decrease of the next step, or the actual one, is below ``tolerance`` x cost, when no
    parameter moves by more than ``sqrt(tolerance)`` relative, when no damped step lowers
    the cost, or after ``max_iterations`` gradients. ``r``: the residuals at ``x`` when
    known. Returns (x, status, iterations).
    """
    x = np.asarray(x, float)
    H = np.asarray(H, float)
    r = obj.residuals(x) if r is None else np.asarray(r, float)
    cost = loss_cost(r, loss, f_scale)
    g = obj.gradient(x, loss_weights(r, loss, f_scale) * r)
    lam, status, k = 1e-3, 'max iterations', 0
    while k < max_iterations:
        k += 1
        if on_iteration is not None:
            on_iteration()
        d = np.maximum(np.diag(H), 1e-12 * max(np.diag(H).max(), 1e-300))
        if se is not None and step_in_stderrs(H, g, x, lo, hi, se) < stop_stderrs:
            status = f'refine: the next step is below {stop_stderrs:g} standard errors'
            break
        newton = bounded_step(H, g, x, lo, hi)
        if -(g @ newton + 0.5 * newton @ H @ newton) < tolerance * cost:
            status = 'refine: predicted decrease below tolerance'
            break
        for _ in range(MAX_TRIALS):
            step = bounded_step(H, g, x, lo, hi, lam * np.diag(d))
            pred = -(g @ step + 0.5 * step @ H @ step)
            if pred <= 0:
                lam *= 4.0
                continue
            rn = obj.residuals(x + step)
            cn = loss_cost(rn, loss, f_scale)
            if cn < cost:
                break
            lam *= 4.0
        else:
            return x, 'refine: no damped step lowers the cost', k
        rho = (cost - cn) / pred
        lam = max(lam / 3.0 if rho > 0.75 else (lam * 2.0 if rho < 0.25 else lam), 1e-12)
        decrease = cost - cn
        x, r, cost = x + step, rn, cn
        if decrease < tolerance * cost:
            status = 'refine: cost decrease below tolerance'
            break
        if np.max(np.abs(step) / np.maximum(np.abs(x), 1e-12)) < math.sqrt(tolerance):
            status = 'refine: parameter change below sqrt(tolerance)'
            break
        gn = obj.gradient(x, loss_weights(r, loss, f_scale) * r)
        H, g = bfgs_update(H, step, gn - g), gn
    return x, status, k


def calibrate(sc: Spacecraft, params: list, view_factors, fit: FitData,
              heldout: FitData | None = None, *, max_iterations: int = 30,
              tolerance: float = 1e-8, loss: str = 'linear', progress=None,
              objective: str = 'sample', chains: ChainData | None = None,
              heldout_chains: ChainData | None = None,
              fit_samples: int | None = None,
              jacobian_samples: int | None = JACOBIAN_SAMPLES,
              stop_stderrs: float = STOP_STDERRS) -> CalibrationResult:
    """
    Fit ``params`` to ``fit`` (see the module docstring); errors on ``heldout`` too.

    ``loss``: 'linear' (least squares) or 'soft_l1' (robust, about the absolute error for
    residuals above the start MAE; it weighs the bulk of the nodes over a few large
    model-form differences). ``objective``: 'sample', 'rollout' (the chained rollouts
    ``chains``) or 'both' (:class:`Objective`). ``fit_samples``: the optimizer sees at
    most this many of the fitting samples, evenly spread; the reported errors are on all
    of them. ``jacobian_samples``: each Jacobian (about ``samples x (1 + p)`` solves)
    takes at most this many of the samples the optimizer sees (None: all). With fewer,
    the fit runs in two phases: scipy's trust-region LM on the subset of
    :func:`jacobian_subset`, then :func:`refine` on every sample (cost and gradient on
    all, the subset's Gauss-Newton matrix with BFGS corrections). The standard errors and
    :func:`identifiability` come from the Gauss-Newton matrix at the optimum (of the
    subset, scaled to all samples, when ``jacobian_samples`` is smaller) and the
    residuals of all of them. Each phase stops when its next Gauss-Newton step moves no
    parameter by more than ``stop_stderrs`` of its standard error (the larger of the
    robust and the conventional one, :func:`step_in_stderrs`; 0: not checked), when the
    relative change of the cost, of the parameters or the gradient falls below
    ``tolerance`` (scipy's ftol / xtol / gtol), or after ``max_iterations`` iterations
    (Jacobians, then the refinement's gradients).
    Raises :class:`CalibrationError` when the fit diverges (its cost after the fit is not
    finite or larger than before).
    """
    if loss not in LOSSES:
        raise CalibrationError(f'loss must be one of {", ".join(LOSSES)}, got {loss!r}')
    if jacobian_samples is not None and jacobian_samples < 1:
        raise CalibrationError(f'jacobian samples must be >= 1, got {jacobian_samples}')
    if not stop_stderrs >= 0:
        raise CalibrationError(f'stop_stderrs must be >= 0, got {stop_stderrs}')
    t0 = time.perf_counter()
    used = fit.subset(spread_subset(len(fit), fit_samples))
    obj = Objective(sc, params, view_factors, used, objective=objective, chains=chains)
    x0 = np.ones(len(params))
    if not obj.stable(x0):
        raise CalibrationError('the start values give an unstable explicit step (solver.dt)')
    lo = np.array([p.lo for p in params]) / obj.scale
    hi = np.array([p.hi for p in params]) / obj.scale
    state = {'iterations': 0}
    n_used = len(used) if objective != 'rollout' else 0
    sub = jacobian_samples is not None and n_used > jacobian_samples
    first = jacobian_subset(n_used, jacobian_samples) if sub else None

    def tick():
        state['iterations'] += 1
        if progress is not None:
            progress(state['iterations'])

    def jac(x):
        J = obj.jacobian(x, first)
        state['J'] = (np.array(x), J.copy())   # scipy scales J in place for a robust loss
        tick()
        return J

    pred0 = obj.predict(x0, fit)
    before = errors(sc, pred0, fit)
    if not math.isfinite(before['mae_K']):
        raise CalibrationError('the model is not finite at the start values')
    r0 = obj.residuals(x0)
    cache = {'x0': obj.residuals(x0, first) if sub else r0}

    def fun(x):                 # scipy starts at x0: its residuals are known already
        if 'x0' in cache and np.array_equal(x, x0):
            return cache.pop('x0')
        return obj.residuals(x, first)
    f_scale = max(float(np.mean(np.abs(r0))), 1e-6)

    def near_optimum(intermediate_result):    # scipy passes its state to this name
        """Stop scipy (its callback) where the next step is below stop_stderrs (subset)."""
        x, r = intermediate_result.x, np.asarray(intermediate_result.fun, float)
        xj, J = state.get('J', (None, None))
        if not stop_stderrs > 0 or xj is None or not np.array_equal(xj, x):
            return
        H = gauss_newton(obj, first, J, x, loss, f_scale, r=r)[0]
        w = _row_scale(obj, first, len(r)) * loss_weights(r, loss, f_scale)
        cov, robust = standard_errors(obj, first, J, x, r, loss=loss, f_scale=f_scale)[1:3]
        if step_in_stderrs(H, J.T @ (w * r), x, lo, hi,
                           interval_stderr(stderr_of(cov), robust)) < stop_stderrs:
            raise StopIteration
    try:
        res = least_squares(fun, x0, jac=jac, bounds=(lo, hi), method='trf',
                            x_scale='jac', ftol=tolerance, xtol=tolerance, gtol=tolerance,
                            max_nfev=max_iterations, loss=loss, f_scale=f_scale,
                            callback=near_optimum)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise CalibrationError(f'divergent fit: {exc}') from None
    x = res.x
    status = res.message if res.status != -2 else \
        f'the next step is below {stop_stderrs:g} standard errors'
    if sub and state['iterations'] < max_iterations:
        x1 = np.clip(x, lo, hi)
        xj, J1 = state.get('J', (None, None))
        if xj is None or not np.array_equal(xj, x1):
            J1 = obj.jacobian(x1, first)
        r_sub, r_all = obj.residuals(x1, first), obj.residuals(x1)
        H0 = gauss_newton(obj, first, J1, x1, loss, f_scale, r=r_sub)[0]
        cov, robust = standard_errors(obj, first, J1, x1, r_sub, loss=loss, f_scale=f_scale,
                                      sum_sq=float(r_all @ r_all), n_rows=len(r_all))[1:3]
        se = interval_stderr(stderr_of(cov), robust) if stop_stderrs > 0 else None
        x, status2, _ = refine(obj, x1, lo, hi, H0, loss=loss, f_scale=f_scale,
                               max_iterations=max_iterations - state['iterations'],
                               tolerance=tolerance, on_iteration=tick,
                               se=se, stop_stderrs=stop_stderrs, r=r_all)
        status = f'{status}; {status2}'
    if not obj.stable(x):
        raise CalibrationError('divergent fit: the fitted values give an unstable step')
    pred = obj.predict(x, fit)
    after = errors(sc, pred, fit)
    r1 = obj.residuals(x)
    c0, c1 = loss_cost(r0, loss, f_scale), loss_cost(r1, loss, f_scale)
    if not (math.isfinite(after['mae_K']) and math.isfinite(c1)) or c1 > c0 * (1 + 1e-9):
        raise CalibrationError(f'divergent fit: cost {c0:.4g} -> {c1:.4g}, RMSE '
                               f'{before["rmse_K"]:.4g} K -> {after["rmse_K"]:.4g} K '
                               f'({res.message})')
    # the Gauss-Newton matrix at the optimum, over all the residuals the optimizer saw
    xj, J = state.get('J', (None, None))
    if xj is None or not np.array_equal(xj, x):
        J = obj.jacobian(x, first)
    sum_sq = float(r1 @ r1)
    H, cov, robust_cov, units = standard_errors(
        obj, first, J, x, obj.residuals(x, first) if sub else r1, loss=loss,
        f_scale=f_scale, sum_sq=sum_sq, n_rows=len(r1))
    sd = stderr_of(cov)
    corr = cov / np.where(sd[:, None] * sd[None, :] > 0, sd[:, None] * sd[None, :], 1.0)
    ident = identifiability(H, sum_sq, x, obj.scale, robust_cov=robust_cov, units=units,
                            stderr=sd * obj.scale)
    hb = ha = None
    if heldout is not None and len(heldout):
        hb = errors(sc, obj.predict(x0, heldout), heldout)
        ha = errors(sc, obj.predict(x, heldout), heldout)
    rollout = None
    if chains is not None and len(chains):
        rollout = {'fit': _chain_errors(sc, obj, x0, x, chains), 'heldout': None}
        if heldout_chains is not None and len(heldout_chains):
            rollout['heldout'] = _chain_errors(sc, obj, x0, x, heldout_chains)
    return CalibrationResult(params=params, fitted=x * obj.scale, stderr=sd * obj.scale,
                             correlation=corr, iterations=state['iterations'],
                             seconds=time.perf_counter() - t0, status=status,
                             fit_before=before, fit_after=after, heldout_before=hb,
                             heldout_after=ha, objective=objective, rollout=rollout,
                             samples_fitted=len(used) if len(used) < len(fit) else None,
                             identifiability=ident,
                             jacobian_samples=len(first) if sub else None,
                             residual_rms_K=math.sqrt(sum_sq / max(1, len(r1))),
                             units=units, unit_kind='group' if obj.grouped else 'sample')


def _chain_errors(sc, obj: Objective, x0, x, chains: ChainData) -> dict:
    """Before / after errors over every observed segment end of ``chains``."""
    flat = chains.flat()
    n = sc.n_dense
    return {'before': errors(sc, obj.predict_chains(x0, chains).reshape(-1, n), flat),
            'after': errors(sc, obj.predict_chains(x, chains).reshape(-1, n), flat)}


# ----------------------------------------------------------------------------- the file

def calibrated_document(text: str, values: dict) -> dict:
    """Return the spacecraft file's YAML document (``text``) with fitted ``values`` set."""
    import yaml
    data = yaml.safe_load(text)
    for name, v in values.items():
        kind, _, rest = name.partition('.')
        if kind == 'materials':
            m, k = rest.rsplit('.', 1)
            data['materials'][m][k] = float(v)
        elif kind == 'conductors':
            entry = next(c for c in data['conductors'] if c.get('name') == rest)
            entry['conductance'] = float(v)
        else:
            data.setdefault('dissipation', {})
            data['dissipation'] = dict(data['dissipation'] or {})
            data['dissipation'][rest] = float(v)
    return data

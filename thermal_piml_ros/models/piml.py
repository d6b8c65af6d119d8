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
PIML-A / PIML-AS inference.

The transfer network picks an integer nodalization (and, for PIML-AS, per-surface
shifts) from the state and loads; the embedded FD solver runs at the **rounded** counts
in the padded layout (one compiled function per padding bucket), and the shift is added
per surface.

**The physics floor**: a checkpoint with a novelty score
(:class:`~.novelty.NoveltyScore`, fitted on the training split) has every request scored
in :meth:`PimlModel.choose`. A request whose score is above the score's threshold is
outside the training data: it is solved at the *floor nodalization* (:data:`FLOOR_KINDS`;
default :data:`DEFAULT_FLOOR`, LF's) with no shift, as *floor segments*
(:mod:`~thermal_piml_ros.physics.floor_segments`): the nodalization's fixed network with
its heat balance corrected to the dense model's at the segment start
(:mod:`~thermal_piml_ros.physics.coarse_correction`), up-sampled, plus a fine part that
relaxes from the start's towards the one the loads sustain under the dense model
(:mod:`~thermal_piml_ros.physics.fine_structure`); the caller is told
(:meth:`PimlModel.floor_note`). A checkpoint's :class:`~.floor_refinement.FloorRefinement`
gives a surface whose load the floor nodalization cannot place the dense count (padded
layout, LF's output form plus the fine part, no correction; the other surfaces keep the
floor's counts). Below the threshold the PIML-AS shift
is scaled by :meth:`~.novelty.NoveltyScore.shift_factor` (1 inside the data, 0 at the
threshold).
Forecasts decide per 50 s segment (:meth:`PimlModel.chain_segments`), so a forecast
leaves the floor when its state returns to the data; consecutive floor segments carry the
floor's coarse state and fine part, so a forecast on the floor throughout is the floor
segments chained from its start.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import time

import numpy as np
from thermal_piml_ros.common.constants import DEFAULT_TEMPERATURE_K
from thermal_piml_ros.common.cpu_threads import single_threaded_torch
from thermal_piml_ros.models.base import Prediction, ThermalModel
from thermal_piml_ros.models.physical import LF_NODES
from thermal_piml_ros.models.transfer_net import Featurizer, TransferInference, TransferNet
from thermal_piml_ros.physics.batch_solver import BatchSolver, solve_one
from thermal_piml_ros.physics.coarse_correction import coarse_state
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
from thermal_piml_ros.physics.fine_structure import (coarse_weights, dense_decay_operator,
                                                     fine_part, fine_structure,
                                                     surface_response)
from thermal_piml_ros.physics.floor_segments import floor_constants, solve_floor_segments
from thermal_piml_ros.physics.resampling import load_downsampler
from thermal_piml_ros.physics.segment_solver import separable_maps, solve_segment
import torch

WARM_NODALIZATIONS = 256    # networks built by PimlModel.warm_up (most frequent first)
# PimlModel.choose rounds the fast path's node counts only when every count is at least this
# far from a half-integer (the fast path differs from torch by < 1e-5 nodes); else torch.
ROUND_MARGIN = 1e-3
# The floor nodalization: 'lf' (LF's, LF_NODES per surface dimension), 'n_max' (the network's
# largest count on every surface), 'dense' (the dense mesh). Measured on the OOD suite:
# docs/learning.md.
FLOOR_KINDS = ('lf', 'n_max', 'dense')
DEFAULT_FLOOR = 'lf'
# A refined floor nodalization solves in LF's output form (the coarse solution up-sampled),
# not the increment form of the network (T0 + U (T_c - L T0), which keeps T0's fine
# structure unchanged), and adds the relaxing fine part (physics/fine_structure.py); at the
# floor nodalization itself the floor segments (physics/floor_segments.py) do both.
FLOOR_INCREMENT = False
# The most floor segments solved in one call (chain_segments' runs: 1, 2, 4, ... of them)
FLOOR_BATCH = 16


@dataclass
class PimlPrediction(Prediction):
    """A PIML :class:`~.base.Prediction` with the physics floor's note ('' inside the data)."""

    floor_note: str = ''


@torch.no_grad()
def chosen_nodalizations(net: TransferNet, features: np.ndarray) -> tuple:
    """
    Return the nodalizations ``net`` chooses for the rows of ``features``, with counts.

    Returns (distinct nodalizations as lists, their counts), most frequent first, of the
    rounded choices; ``features`` is raw featurizer output.
    """
    nodes, _ = net.eval()(torch.from_numpy(np.asarray(features, np.float64)))
    rows, counts = np.unique(round_nodes(nodes, net.cfg.n_min, net.cfg.n_max), axis=0,
                             return_counts=True)
    order = np.lexsort((np.arange(len(counts)), -counts))    # stable: by count, then by value
    return [[int(n) for n in rows[i]] for i in order], [int(counts[i]) for i in order]


class PimlModel(ThermalModel):
    """PIML-A / PIML-AS: transfer network -> integer nodalization (+ shift) -> FD solve."""

    def __init__(self, physics: PhysicsSolver, net: TransferNet, name: str, checkpoint=None,
                 nodalizations=(), novelty=None, floor: str | None = None, refinement=None):
        super().__init__(physics)
        single_threaded_torch()
        self.name = name
        self.nodalizations = [tuple(n) for n in nodalizations]
        self.net = net.eval()
        self.cfg = net.cfg
        self.checkpoint = checkpoint
        self.featurizer = Featurizer(self.sc, self.cfg)
        self.fast = None if self.cfg.shift else TransferInference(self.featurizer, self.net,
                                                                  ROUND_MARGIN)
        off = self.sc.dense_offsets
        self.surface_of = np.repeat(np.arange(len(self.sc.surfaces)), np.diff(off))
        self.last_nodes = None
        self._batch = {}
        self.novelty = novelty
        self.floor_kind = DEFAULT_FLOOR if floor is None else floor
        self.floor_nodalization = floor_nodalization(self.sc, self.cfg, self.floor_kind)
        # the refinement applies to the floor nodalization it was fitted at
        self.refinement = refinement if refinement is not None and \
            refinement.base == self.floor_nodalization else None

    def choose(self, T0, Q):
        """
        (nodalizations (B, S) int, shifts (B, S) K or None) for dense T0, Q (B, N).

        PIML-A takes the one-call fast path (:class:`~.transfer_net.TransferInference`)
        unless a count lies within :data:`ROUND_MARGIN` of a half-integer (or is not
        finite); then, and for PIML-AS, the torch network decides. Then the physics floor
        (module docstring): a row outside the training data gets the floor nodalization
        and no shift; a PIML-AS shift is scaled by the novelty's shift factor.
        """
        return self.choose_with_floor(T0, Q)[:2]

    def choose_with_floor(self, T0, Q):
        """:meth:`choose` plus its :class:`~.novelty.FloorDecision` (None without a score)."""
        T0, Q = np.atleast_2d(np.asarray(T0, float)), np.atleast_2d(np.asarray(Q, float))
        if self.novelty is None:
            return (*self._choose_net(T0, Q), None)
        decision, floor_nod = self._floor_decision(T0, Q)
        if decision.outside.all():                # the network is not needed
            return floor_nod, None, decision
        nod, shift = self._choose_net(T0, Q)
        if decision.outside.any():
            nod = np.array(nod, copy=True)
            nod[decision.outside] = floor_nod[decision.outside]
        if shift is not None and (decision.shift_factor != 1.0).any():
            shift = shift * decision.shift_factor[:, None]
        return nod, shift, decision

    def _floor_decision(self, T0, Q) -> tuple:
        """
        Return the novelty's decision (with the refined surfaces) and the floor nodalizations.

        The nodalizations (B, S) are None when no row is outside the data.
        """
        decision = self.novelty.floor(T0, Q)
        if not decision.outside.any():
            return decision, None
        floor_nod, refined = self.floor_nodalizations(Q)
        if refined is not None:
            decision = dataclasses.replace(decision, refined=refined & decision.outside[:, None])
        return decision, floor_nod

    def floor_nodalizations(self, Q) -> tuple:
        """
        Return the floor's ((B, S) nodalizations, (B, S) refined or None) for loads Q (B, N).

        Without a refinement every row is the floor nodalization (refined None).
        """
        if self.refinement is None:
            return np.tile(np.asarray(self.floor_nodalization, np.int64), (len(Q), 1)), None
        return self.refinement.refine(Q)

    def _choose_net(self, T0, Q):
        if self.fast is not None:
            counts, sure = self.fast(T0, Q)
            if sure.all():
                return counts, None
            if sure.any():
                counts[~sure] = self.choose_reference(T0[~sure], Q[~sure])[0]
                return counts, None
        return self.choose_reference(T0, Q)

    def floor_note(self, T0, Q) -> str:
        """
        Return '' inside the training data, else the one-line note of the physics floor.

        ``T0``, ``Q``: one dense request (N,); the note names the score and threshold.
        """
        if self.novelty is None:
            return ''
        return self.floor_notes(self._floor_decision(np.atleast_2d(T0), np.atleast_2d(Q))[0],
                                1)[0]

    def choose_reference(self, T0, Q):
        """:meth:`choose` through the torch network (the reference path)."""
        feats = torch.from_numpy(self.featurizer(T0, Q))
        with torch.inference_mode():
            nodes, shift = self.net(feats)
        nod = round_nodes(nodes, self.cfg.n_min, self.cfg.n_max)
        return nod, (None if shift is None else shift.numpy().astype(float))

    def predict(self, T0, Q, horizon_s=None) -> Prediction:
        """:meth:`~.base.ThermalModel.predict`, with ``floor_note`` (:meth:`floor_note`'s text)."""
        t = time.perf_counter()
        T, nods, decision = self.solve_batch(np.asarray(T0, float)[None],
                                             np.asarray(Q, float)[None], horizon_s)
        return PimlPrediction(self.name, np.asarray(T[0]), tuple(int(n) for n in nods[0]),
                              time.perf_counter() - t, self.floor_notes(decision, 1)[0])

    def floor_notes(self, decision, n: int) -> list:
        """Return the floor note of each of ``n`` solved rows ('' inside the data)."""
        if decision is None:
            return [''] * n
        names = self.sc.surface_names
        refined = [[] for _ in range(n)] if decision.refined is None else \
            [[names[j] for j in np.flatnonzero(row)] for row in decision.refined]
        return [floor_text(self.name, float(s), decision.threshold, self.floor_kind, r)
                if out else '' for s, out, r in zip(decision.score, decision.outside, refined)]

    def predict_batch(self, T0, Q, horizon_s=None):
        return self.solve_batch(T0, Q, horizon_s)[:2]

    def solve_batch(self, T0, Q, horizon_s=None):
        """:meth:`predict_batch` plus its :class:`~.novelty.FloorDecision` (or None)."""
        T0 = self.physics.check_dense('initial temperatures', T0, kelvin=True)
        Q = self.physics.check_dense('loads', Q, kelvin=False)
        T0, Q = np.atleast_2d(T0), np.atleast_2d(Q)
        nod, shift, decision = self.choose_with_floor(T0, Q)
        nods = [tuple(int(n) for n in row) for row in nod]
        steps = self.physics.n_steps(horizon_s)
        floored = np.zeros(len(nods), bool) if decision is None else decision.outside
        if len(nods) == 1 and floored[0]:     # the floor's solve (LF's: fixed layout)
            out = self.floor_solve(T0, Q, floored, horizon_s, nods)
        elif len(nods) == 1:
            out = solve_one(self.physics, nods[0], T0[0], Q[0], steps, self.cfg.increment)[None]
        else:
            if steps not in self._batch:
                self._batch[steps] = BatchSolver(self.physics, steps * self.sc.solver.dt,
                                                 self.cfg.increment)
            # the whole group, floored rows too: the batcher compiled the group's size
            out = self.floor_solve(T0, Q, floored, horizon_s, nods) if floored.all() else \
                self._batch[steps].solve(T0, Q, nods)
            if floored.any() and not floored.all():
                out[floored] = self.floor_solve(T0, Q, floored, horizon_s, nods)[floored]
        if shift is not None:
            out = out + shift[:, self.surface_of]
        self.last_nodes = int(self.sc.node_total(nods[-1]))
        return out, nods, decision

    def floor_solve(self, T0, Q, rows, horizon_s, nods):
        """
        Return (B, N) with the floor's solve in the ``rows`` (bool (B,)) of dense T0, Q (B, N).

        ``nods``: the rows' nodalizations. One request at a time (a stacked rollout differs
        from single ones in the float32 radiation term). At the floor nodalization one floor
        segment (:mod:`~thermal_piml_ros.physics.floor_segments`: LF's network, its heat
        balance corrected, plus the fine part); refined ones in LF's output form (padded
        layout) plus the start's fine structure relaxed over the horizon towards the one
        the loads sustain
        (:mod:`~thermal_piml_ros.physics.fine_structure`).
        """
        out = np.zeros_like(T0)
        steps = self.physics.n_steps(horizon_s)
        t = steps * self.sc.solver.dt
        for i in np.flatnonzero(rows):
            nod = tuple(nods[i])
            if nod == self.floor_nodalization:
                net = self.physics.network(nod, 'fixed')
                self.physics.check_stable(net, T0[i])
                out[i] = solve_floor_segments(self.physics, net, *self.floor_start(net, T0[i]),
                                              Q[i][None], [[steps]])[0][0][-1]
                continue
            out[i] = self.physics.solve(T0[i], Q[i], nod, horizon_s, layout='padded')
            fine = fine_structure(self.physics, nod, T0[i], Q[i])
            if fine is not None:
                out[i] = fine.add_to(out[i], t)
        return out

    def chain_segments(self, T0, Q_seg, bounds, seg_bounds, floor_log: list | None = None):
        """
        Chain segments [seg_bounds[s], seg_bounds[s + 1]] (solver steps) with loads Q_seg[s].

        Per segment the nodalization (and shift) is chosen once, from the state at its start
        and its loads, and one call of :func:`~.segment_solver.solve_segment` solves it
        with a dense state at every piece end (the ``bounds`` inside it; every segment bound
        is a piece bound): the steps of :meth:`predict` over the segment, split there. A
        PIML-AS shift enters the states inside a segment in proportion to the time elapsed
        in it (all of it at its end). ``floor_log``: if given, receives one (segment,
        novelty score) per segment that took the physics floor.

        Segments on the floor come in runs (:meth:`_floor_run`): from a floored segment,
        one floor segment after another
        (:func:`~thermal_piml_ros.physics.floor_segments.solve_floor_segments`: LF's
        network with its heat balance corrected, plus the fine part), as long as the next
        start is outside the training data and its loads are not refined. A floor segment
        that follows one continues from its coarse state and fine part (run or not); the
        first one after a segment of the network or a refined one starts from the dense
        state (:meth:`floor_start`). A refined floor segment is solved on its own (padded
        layout) in LF's output form, its start's fine structure relaxing over it towards
        the one its loads sustain (:mod:`~thermal_piml_ros.physics.fine_structure`).

        Returns (dense states (M, N) at bounds[1:], the nodalization of every segment).
        """
        physics = self.physics
        T = np.asarray(T0, float)
        out, nods = np.empty((len(bounds) - 1, T.size)), []
        first = np.searchsorted(bounds, seg_bounds)       # the first piece of every segment
        if not np.array_equal(bounds[np.minimum(first, len(bounds) - 1)], seg_bounds):
            raise ValueError('every segment bound must be a piece bound')
        steps = np.diff(bounds)
        n_seg, s = len(seg_bounds) - 1, 0
        # which segments' loads the floor refines: once for the chain (the runs' cut points)
        refined = None if self.refinement is None or self.novelty is None else \
            self.refinement.refine(Q_seg[:n_seg])[1].any(axis=1)
        carry = None        # (coarse end, fine structure, start step) of a floor run before
        while s < n_seg:
            nod_rows, shift, decision = self.choose_with_floor(T[None], Q_seg[s][None])
            floored = decision is not None and bool(decision.outside[0])
            nod = tuple(int(n) for n in nod_rows[0])
            if floored and nod == self.floor_nodalization:
                s, T, carry = self._floor_run(T, Q_seg, steps, first, s,
                                              float(decision.score[0]), out, nods, floor_log,
                                              refined, carry)
                continue
            carry = None
            a, b = seg_bounds[s], seg_bounds[s + 1]
            k, k_end = first[s], first[s + 1]
            sub = steps[k:k_end]
            net = physics.padded_network(nod)
            physics.check_stable(net, T)
            dense = solve_segment(net, separable_maps(self.sc, nod, net.n_pad), T, Q_seg[s],
                                  sub, self.increment(floored))   # floored: a refined floor
            fine = fine_structure(physics, nod, T, Q_seg[s]) if floored else None
            if fine is not None:
                dense = fine.add_to(dense, np.cumsum(sub) * self.sc.solver.dt)
            if floored and floor_log is not None:
                floor_log.append((int(s), float(decision.score[0])))
            if shift is not None:
                dense = dense + (np.cumsum(sub) / (b - a))[:, None] * shift[0][self.surface_of]
            out[k:k_end] = dense
            T = dense[-1]
            nods.append(list(nod))
            s += 1
        return out, nods

    def _floor_run(self, T, Q_seg, steps, first, s: int, score: float, out, nods,
                   floor_log, refined=None, carry=None):
        """
        Solve a run of floor segments from segment ``s`` (its start scored ``score``).

        :func:`~thermal_piml_ros.physics.floor_segments.solve_floor_segments` solves 1, 2,
        4, ... up to :data:`FLOOR_BATCH` segments per call (a forecast that goes in and
        out of the floor wastes little, one on the floor throughout calls a few times); the
        run is kept up to the first segment whose start is inside the training data or
        whose loads are refined (``refined``: (segments,) bool, or None), so the decisions
        are those of one segment at a time.
        ``carry``: (coarse state, fine part, up-sampled coarse field) at the end of the
        floor stretch the run continues (the previous run's end), or None to start one from
        ``T`` (:meth:`floor_start`).

        Fills ``out`` and ``nods`` for the segments kept; returns (next segment, its dense
        start, the carry of the stretch).
        """
        physics, nod = self.physics, self.floor_nodalization
        net = physics.network(nod, 'fixed')
        state = self.floor_start(net, T) if carry is None else carry
        n_seg, run = len(first) - 1, 1
        physics.check_stable(net, T)
        while True:         # batches of 1, 2, 4, ... FLOOR_BATCH segments while they stay out
            seg = np.arange(s, min(n_seg, s + run))
            if refined is not None and refined[seg[1:]].any():   # a refined one ends it
                seg = seg[:1 + int(np.flatnonzero(refined[seg[1:]])[0])]
            dense, xs, Fs, Ucs = solve_floor_segments(
                physics, net, *state, Q_seg[seg], [steps[first[j]:first[j + 1]] for j in seg],
                pad_to=run)
            keep, scores = len(seg), [score]
            if keep > 1:                # the starts of the batch's later segments
                later = self.novelty.floor(np.stack([d[-1] for d in dense[:-1]]),
                                           Q_seg[seg[1:]])
                inside = np.flatnonzero(~later.outside)
                keep = 1 + (int(inside[0]) if inside.size else keep - 1)
                scores += [float(x) for x in later.score[:keep - 1]]
            for i in range(keep):
                j = seg[i]
                if i:
                    physics.check_stable(net, dense[i - 1][-1])
                out[first[j]:first[j + 1]] = dense[i]
                nods.append(list(nod))
                if floor_log is not None:
                    floor_log.append((int(j), scores[i]))
            i = keep - 1
            s, T, state = int(seg[i]) + 1, dense[i][-1], (xs[i], Fs[i], Ucs[i])
            if keep < len(seg) or s == n_seg or (refined is not None and refined[s]):
                break
            nxt = self.novelty.floor(T[None], Q_seg[s][None])
            if not nxt.outside[0]:
                break               # back inside the training data
            physics.check_stable(net, T)
            score, run = float(nxt.score[0]), min(2 * run, FLOOR_BATCH)
        return s, T, tuple(state)

    def floor_start(self, net, T) -> tuple:
        """
        Return the floor's (coarse state, fine part, up-sampled coarse field) of dense ``T``.

        The coarse state ``(L U)^-1 L T`` in ``net``'s internal order, ``F = (I - P) T``
        and ``U x = T - F`` (:mod:`~thermal_piml_ros.physics.coarse_correction`).
        """
        F = fine_part(self.sc, self.floor_nodalization, T)
        x = net.to_internal(coarse_state(self.sc, self.floor_nodalization, T), 1.0)
        return x, F, np.asarray(T, float) - F

    def increment(self, floored: bool) -> bool:
        """Return the solver output form: the network's, or the floor's (FLOOR_INCREMENT)."""
        return FLOOR_INCREMENT if floored else self.cfg.increment

    def warm_up_segments(self, nodalizations, pieces=(2,), increment=None) -> None:
        """
        Compile :meth:`chain_segments`' segment solve at ``nodalizations`` (one per bucket).

        ``increment``: the output form (default the network's). See also
        :meth:`warm_up_floor_runs`.
        """
        sc = self.sc
        increment = self.cfg.increment if increment is None else increment
        T0, Q = np.full(sc.n_dense, DEFAULT_TEMPERATURE_K), np.zeros(sc.n_dense)
        for nod in nodalizations:
            net = self.physics.padded_network(tuple(nod))
            for k in pieces:
                solve_segment(net, separable_maps(sc, net.nodalization, net.n_pad), T0, Q,
                              [1] * k, increment)

    def warm_up_floor_runs(self, pieces=(2,)) -> None:
        """Compile the solve of :meth:`chain_segments`' floor segments (runs and refined)."""
        T0 = np.full(self.sc.n_dense, DEFAULT_TEMPERATURE_K)
        net = self.physics.network(self.floor_nodalization, 'fixed')
        run = 1
        while run <= FLOOR_BATCH:       # every batch size of _floor_run
            for k in pieces:
                solve_floor_segments(self.physics, net, *self.floor_start(net, T0),
                                     np.zeros((run, self.sc.n_dense)), [[1] * k] * run)
            run *= 2
        self.warm_up_segments(self._refined_by_bucket(), pieces, self.increment(True))

    def _refined_by_bucket(self) -> list:
        """
        Build the networks of the refined floor nodalizations warm-up covers; one per bucket.

        Up to :data:`~.floor_refinement.WARM_REFINED` refined surfaces (e.g. main_4 and
        solar_array_1 at negative betas): a request then assembles no network.
        """
        if self.refinement is None:
            return []
        by_bucket = {}
        for nod in self.refinement.warm_nodalizations():
            by_bucket.setdefault(self.physics.padded_network(nod).n_pad, nod)
        return list(by_bucket.values())

    def warm_up(self) -> None:
        """
        Warm up with one prediction, then the networks of the most frequent nodalizations.

        The prediction includes the torch choice, so that a first state near a rounding edge
        compiles nothing; the nodalizations are the checkpoint's most frequent ones.
        """
        super().warm_up()
        N = self.sc.n_dense
        self.choose_reference(np.full((1, N), DEFAULT_TEMPERATURE_K), np.zeros((1, N)))
        for nod in self.nodalizations[:WARM_NODALIZATIONS]:
            self.physics.padded_network(nod)
        if self.novelty is not None:   # the floor's solve (LF's), refined ones, fine structure
            T0 = np.full(N, DEFAULT_TEMPERATURE_K)
            net = self.physics.network(self.floor_nodalization, 'fixed')
            solve_floor_segments(self.physics, net, *self.floor_start(net, T0),
                                 np.zeros((1, N)), [[1]])
            self.physics.warm_up(padded=self._refined_by_bucket())
            dense_decay_operator(self.physics)
            warm = [self.floor_nodalization] + ([] if self.refinement is None else
                                                self.refinement.warm_nodalizations())
            for nod in warm:    # the resampling maps, (L U)^-1 and responses of the fine part
                load_downsampler(self.sc, tuple(nod))
                coarse_weights(self.sc, tuple(nod))
                for s, n in enumerate(nod):
                    surface_response(self.physics, s, int(n))
            dense_decay_operator(self.physics).power(T0, np.zeros(N))
            floor_constants(self.physics, self.floor_nodalization)


def round_nodes(nodes, n_min: int, n_max: int) -> np.ndarray:
    """(B, S) integer nodalizations used at inference (round half up, clipped)."""
    n = nodes.detach().cpu().numpy() if isinstance(nodes, torch.Tensor) else np.asarray(nodes)
    return np.clip(np.floor(n + 0.5), n_min, n_max).astype(np.int64)


def floor_nodalization(sc, cfg, kind: str) -> tuple:
    """Return the floor nodalization ``kind`` (one of :data:`FLOOR_KINDS`) of ``sc``."""
    lim = sc.node_limits
    if kind == 'lf':
        return sc.uniform_nodalization(min(max(LF_NODES, lim.min), lim.max))
    if kind == 'n_max':
        return sc.check_nodalization([min(int(cfg.n_max), lim.max)] * len(sc.surfaces))
    if kind == 'dense':
        return tuple(sc.dense_nodalization)
    raise ValueError(f'physics floor must be one of {", ".join(FLOOR_KINDS)}, got {kind!r}')


def floor_text(name: str, score: float, threshold: float, kind: str, refined=()) -> str:
    """
    Return the one-line note of a request served by the physics floor.

    ``refined``: the names of the surfaces the floor solved at the dense count.
    """
    more = f'; dense mesh on {", ".join(refined)}: load beyond training' if refined else ''
    return (f'{name}: input outside training data (novelty {score:.3g} > {threshold:.3g}): '
            f'physics floor ({kind} nodalization, no shift{more})')

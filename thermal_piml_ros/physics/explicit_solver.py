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
The differentiable explicit finite-difference solver (JAX).

One explicit Euler step of the network built by :mod:`.network`:

    T <- T + dt / C * (Q + source - rad_diag T^4 + rad @ T^4 + conduction(T))

built from small pure pieces (:func:`power`, :func:`step`) and rolled out with
``lax.fori_loop`` (reverse-mode differentiable: it lowers to a scan when the
trip count is static). Temperatures are float64; the radiation matrix may be
stored in float32 (see :func:`network.build_network`).

Arrays may carry leading batch dimensions: ``T0`` and ``Q`` of shape (P,) or
(B, P) with one shared operator; :func:`rollout_per_sample` vmaps over
per-sample operators (for training, where every sample has its own
nodalization inside one padding bucket).

Compiles: a compiled function is keyed by the array shapes, so the design fixes
which shapes exist -- fixed layouts (HF, LF) have one each; variable
nodalizations are padded to one of :data:`BUCKETS`.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

# Padded node-vector lengths for variable nodalizations (any total up to 832 nodes).
BUCKETS = (40, 48, 64, 80, 96, 128, 160, 192, 256, 320, 384, 512, 640, 832)


def bucket_size(n_nodes: int) -> int:
    for b in BUCKETS:
        if n_nodes <= b:
            return b
    return int(-(-n_nodes // 64) * 64)


def power(op, T, Q):
    """Net power into every node, W. Node-first layout: T, Q of shape (P,) or (P, B)."""
    T2 = T * T
    T4 = T2 * T2
    nc = op.rad.shape[-1]
    cross = jnp.matmul(op.rad, T4[:nc].astype(op.rad.dtype)).astype(T.dtype)
    if nc < T.shape[0]:
        cross = jnp.concatenate([cross, jnp.zeros((T.shape[0] - nc,) + T.shape[1:], T.dtype)])
    diag = (slice(None),) + (None,) * (T.ndim - 1)
    cond = op.cond.power(T)
    return Q + op.source[diag] - op.rad_diag[diag] * T4 + cross + cond


def step(op, T, Q):
    """One explicit Euler step of length op.dt (node-first layout)."""
    scale = (op.dt * op.inv_c)[(slice(None),) + (None,) * (T.ndim - 1)]
    return T + scale * power(op, T, Q)


def rollout(op, T0, Q, n_steps):
    """
    Temperatures after ``n_steps`` explicit steps with constant loads Q.

    T0, Q: (P,) or (B, P) in the network's internal order. Returns the same shape.
    """
    T = jnp.moveaxis(T0, -1, 0)
    Qn = jnp.moveaxis(jnp.broadcast_to(Q, T0.shape), -1, 0)
    T = jax.lax.fori_loop(0, n_steps, lambda _, x: step(op, x, Qn), T)
    return jnp.moveaxis(T, 0, -1)


def rollout_sequence(op, T0, Q_seq, n_steps):
    """
    Chain segments of ``n_steps`` with loads Q_seq[k] held over segment k.

    T0: (P,); Q_seq: (M, P). Returns (M, P): the temperatures at the end of each segment.
    """
    def segment(T, Q):
        T = rollout(op, T, Q, n_steps)
        return T, T
    return jax.lax.scan(segment, T0, Q_seq)[1]


def rollout_chains(op, T0, Q_seq, n_steps):
    """
    Batched :func:`rollout_sequence`: B chains of M segments of ``n_steps``.

    T0: (B, P); Q_seq: (B, M, P), loads of segment k of every chain. Returns (B, M, P): the
    temperatures at the end of each segment (differentiable like :func:`rollout`).
    """
    def segment(T, Q):
        T = rollout(op, T, Q, n_steps)
        return T, T
    return jnp.moveaxis(jax.lax.scan(segment, T0, jnp.moveaxis(Q_seq, 1, 0))[1], 0, 1)


# Forward-only entry points: the step count is a traced value (a while loop), so one
# compiled function serves every horizon.
rollout_jit = jax.jit(rollout)
rollout_sequence_jit = jax.jit(rollout_sequence)
power_jit = jax.jit(power)


@functools.partial(jax.jit, static_argnames=('n_steps',))
def rollout_per_sample(ops, T0, Q, n_steps: int):
    """Batched rollout with one operator per sample (leaves stacked on axis 0)."""
    return jax.vmap(lambda o, t, q: rollout(o, t, q, n_steps))(ops, T0, Q)

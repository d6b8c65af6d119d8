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
Calling JAX functions from PyTorch autograd (the JAX <-> PyTorch bridge).

One ``torch.autograd.Function`` (:class:`_JaxVjp`, defined once at import) runs
any JAX function wrapped in a :class:`JaxFunction`:

* ``forward`` turns the tensor arguments into JAX arrays by DLPack (after
  ``.detach().contiguous()``: a transposed or strided tensor would otherwise be
  read with the wrong strides, jax issues #7657 / #17784) and calls a jitted
  ``jax.vjp`` of the function with respect to the arguments that need a
  gradient. The VJP closure (a pytree of residuals) is returned by the jitted
  forward, so the backward pass does **not** recompute the forward.
* ``setup_context`` stores that closure on ``ctx``;
* ``backward`` calls a jitted application of the closure to the incoming
  cotangent and hands the results back by DLPack; inputs that need no gradient
  (and every non-tensor argument) get ``None``.

Arguments that are not tensors (JAX arrays, numpy arrays, pytrees such as a
solver :class:`~thermal_piml_ros.physics.network.Operator`) are passed through to the
JAX function unchanged and are never differentiated. The function must return
one array or a tuple of arrays.

Everything is float64: importing :mod:`thermal_piml_ros.physics.explicit_solver` enables
``jax_enable_x64``; tensors keep their dtype across the bridge.

Example::

    f = JaxFunction(lambda x, y: jnp.sin(x) * y)
    z = f(x_tensor, y_tensor)          # a torch tensor, differentiable in x and y
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import torch


def to_jax(t: torch.Tensor):
    """Convert a torch tensor to a JAX array (DLPack; zero-copy where the layout allows)."""
    return jnp.from_dlpack(t.detach().contiguous())


def to_torch(a) -> torch.Tensor:
    """
    Convert a JAX array to a torch tensor (DLPack, then cloned).

    Cloned because JAX buffers are immutable and torch may write into a gradient in place.
    """
    return torch.from_dlpack(a).clone()


class _Handle:
    """Carries the VJP closure from ``forward`` to ``setup_context`` (not a tensor)."""

    __slots__ = ('vjp', 'mask', 'n_out')

    def __init__(self, vjp, mask, n_out):
        self.vjp, self.mask, self.n_out = vjp, mask, n_out


class JaxFunction:
    """
    A JAX function made callable on torch tensors, differentiable through ``jax.vjp``.

    ``fn(*args)`` takes JAX arrays (and pass-through constants) and returns one array or a
    tuple of arrays. Jitted variants are cached per differentiation mask (which tensor
    arguments need a gradient), so training and inference each compile once per shape.
    """

    def __init__(self, fn, name: str | None = None):
        self.fn = fn
        self.name = name or getattr(fn, '__name__', 'jax_function')
        self._plain = jax.jit(fn)
        self._fwd = {}
        self._bwd = jax.jit(lambda vjp, ct: vjp(ct))

    def forward_vjp(self, mask: tuple):
        """Jitted ``args -> (out, vjp)`` differentiating the arguments where ``mask`` is True."""
        if mask not in self._fwd:
            fn = self.fn

            def fwd(*args):
                diff = [a for a, m in zip(args, mask) if m]

                def partial_fn(*d):
                    it = iter(d)
                    full = [next(it) if m else a for a, m in zip(args, mask)]
                    return fn(*full)
                return jax.vjp(partial_fn, *diff)
            self._fwd[mask] = jax.jit(fwd)
        return self._fwd[mask]

    def __call__(self, *args):
        grad_on = torch.is_grad_enabled()
        mask = tuple(bool(grad_on and isinstance(a, torch.Tensor) and a.requires_grad)
                     for a in args)
        out = _JaxVjp.apply(self, mask, *args)
        return out[0] if len(out) == 2 else out[:-1]


class _JaxVjp(torch.autograd.Function):
    """The one autograd.Function of the bridge: forward + setup_context + backward."""

    @staticmethod
    def forward(jfn: JaxFunction, mask: tuple, *args):
        jargs = [to_jax(a) if isinstance(a, torch.Tensor) else a for a in args]
        if any(mask):
            out, vjp = jfn.forward_vjp(mask)(*jargs)
        else:
            out, vjp = jfn._plain(*jargs), None
        outs = out if isinstance(out, tuple) else (out,)
        handle = _Handle(vjp, mask, len(outs))
        return tuple(to_torch(o) for o in outs) + (handle,)

    @staticmethod
    def setup_context(ctx, inputs, output):
        handle = output[-1]
        ctx.jfn = inputs[0]
        ctx.handle = handle
        ctx.out_meta = [(o.shape, o.dtype) for o in output[:-1]]
        ctx.n_args = len(inputs) - 2

    @staticmethod
    def backward(ctx, *grads):
        handle = ctx.handle
        if handle.vjp is None:
            return (None, None) + (None,) * ctx.n_args
        cts = [to_jax(torch.zeros(shape, dtype=dtype) if g is None else g)
               for g, (shape, dtype) in zip(grads, ctx.out_meta)]
        ct = tuple(cts) if handle.n_out > 1 else cts[0]
        diff_grads = iter(ctx.jfn._bwd(handle.vjp, ct))
        out = [to_torch(next(diff_grads)) if m else None for m in handle.mask]
        return (None, None) + tuple(out)

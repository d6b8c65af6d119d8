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

"""The JAX <-> PyTorch bridge: gradcheck in float64, strided tensors, None gradients."""
from helpers import plate_spacecraft
import jax.numpy as jnp
import numpy as np
import pytest
from thermal_piml_ros.learning.bridge import _JaxVjp, JaxFunction
from thermal_piml_ros.learning.nodalization_relaxation import relaxed_blend, rollout_function
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
import torch


def _t(*shape, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(*shape, generator=g, dtype=torch.float64)


def test_one_autograd_function_defined_once():
    f = JaxFunction(lambda x: x * 2.0)
    g = JaxFunction(lambda x: x * 3.0)
    x = _t(3).requires_grad_()
    assert f(x).grad_fn.__class__.__name__ == g(x).grad_fn.__class__.__name__
    assert issubclass(_JaxVjp, torch.autograd.Function)


def test_gradcheck_elementwise_and_constant_passthrough():
    c = jnp.linspace(0.0, 1.0, 5)
    f = JaxFunction(lambda x, y, c: jnp.sin(x) * y ** 2 + c * x)
    x, y = _t(5).requires_grad_(), _t(5, seed=1).requires_grad_()
    assert torch.autograd.gradcheck(lambda x, y: f(x, y, c), (x, y))


def test_gradcheck_tuple_output_and_matrix():
    f = JaxFunction(lambda a, b: (a @ b, jnp.sum(jnp.tanh(a))))
    a, b = _t(3, 4).requires_grad_(), _t(4, 2, seed=2).requires_grad_()
    assert torch.autograd.gradcheck(lambda a, b: f(a, b), (a, b))


def test_strided_tensor_is_read_correctly():
    f = JaxFunction(lambda m: m @ jnp.arange(3.0))
    base = _t(3, 4)
    mt = base.T                      # (4, 3), not contiguous
    assert not mt.is_contiguous()
    want = mt @ torch.arange(3.0, dtype=torch.float64)
    assert torch.allclose(f(mt), want)
    mt = mt.clone().requires_grad_()
    f(mt).sum().backward()
    assert torch.allclose(mt.grad, torch.arange(3.0, dtype=torch.float64).expand(4, 3))


def test_inputs_without_requires_grad_get_no_gradient():
    calls = []
    f = JaxFunction(lambda x, y: x * y)
    x = _t(4).requires_grad_()
    y = _t(4, seed=3)                 # no gradient wanted
    z = f(x, y)
    z.register_hook(lambda g: calls.append(g))
    z.sum().backward()
    assert torch.allclose(x.grad, y)
    assert y.grad is None
    assert len(calls) == 1
    with torch.no_grad():
        assert not f(x, y).requires_grad


def test_float64_precision_is_kept_through_the_bridge():
    f = JaxFunction(lambda x: x + 1e-12)
    x = torch.ones(2, dtype=torch.float64)
    out = f(x)
    assert out.dtype == torch.float64
    assert float(out[0] - 1.0) == pytest.approx(1e-12, rel=1e-6)


def test_relaxed_blend_passes_gradcheck():
    B, S, N = 2, 3, 7
    surface_of = jnp.asarray(np.array([0, 0, 1, 1, 1, 2, 2]))
    w = torch.rand(B, S, dtype=torch.float64).requires_grad_()
    shift = _t(B, S).requires_grad_()
    lo, hi = _t(B, N, seed=4), _t(B, N, seed=5)
    assert torch.autograd.gradcheck(lambda w, s: relaxed_blend(w, s, lo, hi, surface_of),
                                    (w, shift))


def test_gradcheck_through_the_solver():
    """Reverse mode through every explicit step of the FD solver, against finite differences."""
    sc = plate_spacecraft(dense=3, horizon=1.0)
    n = sc.n_dense
    physics = PhysicsSolver(sc, view_factors=(np.zeros((n, n)), np.ones(n)),
                            rad_dtype=np.float64)
    f, net = rollout_function(physics, sc.dense_nodalization, horizon_s=1.0)
    T0 = torch.tensor(net.to_internal(np.linspace(280.0, 300.0, n), 1.0)).requires_grad_()
    Q = torch.tensor(net.to_internal(np.linspace(0.0, 2.0, n))).requires_grad_()
    assert torch.autograd.gradcheck(f, (T0, Q), eps=1e-4, atol=1e-7, rtol=1e-5)

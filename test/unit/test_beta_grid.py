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

"""Orbit loads at any beta from a beta grid; the bounded, logged loads cache (issues 12, 15)."""
import logging
import math
import threading

from helpers import make_spacecraft, rect
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from thermal_piml_ros.geometry import orbit
from thermal_piml_ros.radiation import cache
from thermal_piml_ros.radiation.beta_grid import BetaGrid, interpolation_error


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / 'cache'))
    cache.clear_memory_cache()
    cache.set_memory_limit(cache.MEMORY_BYTES)
    yield
    cache.clear_memory_cache()
    cache.set_memory_limit(cache.MEMORY_BYTES)


def zenith_plate():          # one plate facing away from the Earth: no shadows
    return make_spacecraft([rect('plate', (0, 0, 0), (0, 0.2, 0), (0.2, 0, 0))], dense=2)


def shading_pair():          # a plate and a fin that shades part of it
    return make_spacecraft([rect('plate', (0, 0, 0), (0, 0.2, 0), (0.2, 0, 0)),
                            rect('fin', (0.1, 0, 0), (0, 0.2, 0), (0, 0, -0.2), sides=2)],
                           dense=3)


def test_grid_betas_are_exact_and_other_betas_the_linear_blend_of_their_neighbours():
    sc = shading_pair()
    grid = BetaGrid(sc, step_deg=30.0)
    assert grid.betas.tolist() == [-90, -60, -30, 0, 30, 60, 90]
    angles = np.arange(0, 360, 7.5)
    exact = cache.exact_table(sc, 30.0).interpolate(angles)
    on = grid.table(30.0).interpolate(angles)
    assert all(np.array_equal(a, b) for a, b in zip(exact, on))
    beta = 41.0
    lo, hi, w = grid.bracket(beta)
    assert (lo, hi) == (30.0, 60.0) and w == pytest.approx(11 / 30)
    s0, a0 = cache.exact_table(sc, lo).interpolate(angles)
    s1, a1 = cache.exact_table(sc, hi).interpolate(angles)
    s, a = grid.table(beta).interpolate(angles)
    np.testing.assert_allclose(s, (1 - w) * s0 + w * s1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a, (1 - w) * a0 + w * a1, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match='divide 180'):
        BetaGrid(sc, step_deg=7.0)
    with pytest.raises(ValueError, match='step'):
        BetaGrid(sc, step_deg=float('nan'))


# the private cache (function-scoped) serves every example: the tables do not change
@settings(max_examples=200, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(theta=st.floats(0.0, 360.0, exclude_max=True), beta=st.sampled_from([30.0, 41.0]))
def test_one_angle_is_bit_for_bit_the_interpolation_of_many(theta, beta):
    """loads_at's scalar path (at_angle) equals interpolate at that angle, exact and blended."""
    table = BetaGrid(shading_pair(), step_deg=30.0).table(beta)
    one = table.at_angle(theta)
    many = table.interpolate(np.array([theta, 123.0]))
    assert all(np.array_equal(a, b[0]) for a, b in zip(one, many))


def test_installed_grid_serves_loads_at_any_beta_with_the_exact_eclipse_and_no_new_table():
    sc = zenith_plate()
    grid = BetaGrid(sc, step_deg=10.0).install()
    grid.fill(load=False)
    assert grid.missing() == []
    files = set((cache.cache_dir()).glob('loads-*.npz'))
    assert len(files) == len(grid.betas)
    for beta in (3.3, -47.25, 89.9):
        for angle in (0.0, 100.5, 180.0, 250.0):
            Q, ecl = cache.loads_at(sc, beta, angle)
            assert cache.last_status['loads'] == 'provider'
            assert ecl == bool(orbit.in_eclipse(sc.environment, beta, angle)[0])
            s, a = grid.table(beta).interpolate(np.array([angle]))
            expected = a[0] + grid.table(beta).earth_ir + (0.0 if ecl else s[0])
            np.testing.assert_allclose(Q, expected, rtol=0, atol=1e-12)
        ol = cache.orbit_loads(sc, beta, np.array([0.0, 180.0]))
        assert ol.solar_W[1].max() == 0.0 or not ol.eclipse[1]
    assert set(cache.cache_dir().glob('loads-*.npz')) == files     # nothing per beta


def test_grid_error_against_the_direct_computation_is_within_the_interpolation_bound():
    # Without shadows, sunlit solar ~ cos(sun angle): linear interpolation in beta is off
    # by at most step^2 / 8 (rad) of the peak load; the albedo is smooth too.
    sc = zenith_plate()
    step = 10.0
    grid = BetaGrid(sc, step_deg=step)
    betas = (5.0, 23.0, -61.0, 84.0)
    angles = np.arange(360.0)
    peak = max(float(cache.exact_table(sc, b).interpolate(angles)[0].max()) for b in betas)
    err = interpolation_error(grid, betas)
    bound = math.radians(step) ** 2 / 8 * peak
    assert 0 < err['max_W'] <= bound
    # With shadows (the fin), the node's grid (2 deg) is off by at most 10 % of the peak
    # node load at a moving shadow edge (the shipped spacecraft: 9 %), 1 % rms.
    sc = shading_pair()
    err = interpolation_error(BetaGrid(sc, step_deg=2.0), (1.0, 41.0))
    peak = float(cache.exact_table(sc, 40.0).interpolate(angles)[0].max())
    assert err['max_W'] <= 0.1 * peak and err['rms_W'] <= 0.01 * peak


def test_loads_cache_is_capped_in_bytes_and_every_miss_is_logged_with_its_cost(caplog):
    sc = zenith_plate()
    one = cache.exact_table(sc, 0.0).nbytes
    cache.clear_memory_cache()
    cache.set_memory_limit(int(2.5 * one))
    with caplog.at_level(logging.INFO, logger='thermal_piml_ros.radiation.cache'):
        for beta in (0.0, 1.0, 2.0, 3.0, 0.0):
            cache.loads_at(sc, beta, 10.0)
    n, used = cache.memory_usage()
    assert n == 2 and used <= 2.5 * one
    misses = [r.getMessage() for r in caplog.records]
    assert len(misses) == 5            # beta 0 from disk (twice: evicted), 1..3 computed
    assert sum('computed in' in m for m in misses) == 3
    assert 'disk in' in misses[-1] and ' ms ' in misses[-1] and 'MB' in misses[-1]
    with pytest.raises(ValueError, match='limit'):
        cache.set_memory_limit(-1)


def test_concurrent_requests_for_one_beta_compute_its_table_once(caplog):
    sc = zenith_plate()
    out = []
    with caplog.at_level(logging.INFO, logger='thermal_piml_ros.radiation.cache'):
        threads = [threading.Thread(target=lambda: out.append(cache.loads_at(sc, 12.5, 3.0)))
                   for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert len(out) == 4 and all(np.array_equal(out[0][0], q) for q, _ in out)
    assert sum('computed in' in r.getMessage() for r in caplog.records) == 1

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

"""Orbit geometry, eclipse, absorbed loads and the cached precompute API (issue 3)."""
import math
import os

from helpers import make_spacecraft, rect, run_cli
from helpers import REPO_ROOT as ROOT
import numpy as np
import pytest

from thermal_piml_ros.geometry import orbit
from thermal_piml_ros.geometry.spacecraft import Environment
from thermal_piml_ros.radiation import cache as precompute
from thermal_piml_ros.radiation.environment_loads import albedo_loads, solar_loads
from thermal_piml_ros.radiation.view_factors import compute_view_factors

S, Q_IR = 1361.0, 237.0
A_PLATE = 0.2 * 0.2


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(precompute.CACHE_ENV, str(tmp_path / 'cache'))
    precompute.clear_memory_cache()
    yield
    precompute.clear_memory_cache()


def zenith_plate(**env):      # one-sided plate facing -Z (away from the Earth)
    return make_spacecraft([rect('plate', (0, 0, 0), (0, 0.2, 0), (0.2, 0, 0))], **env)


def nadir_plate(**env):       # one-sided plate facing +Z (the Earth)
    return make_spacecraft([rect('plate', (0, 0, 0), (0.2, 0, 0), (0, 0.2, 0))], **env)


def eclipse_fraction_formula(beta_deg, r=6371.0, h=500.0):
    x = math.sqrt(h * h + 2 * r * h) / ((r + h) * math.cos(math.radians(beta_deg)))
    return math.acos(x) / math.pi if x < 1 else 0.0


# ----------------------------------------------------------------------------- geometry

def test_sun_direction_eclipse_and_period_follow_the_conventions():
    assert np.allclose(orbit.sun_body(0, 0), [[0, 0, -1]])             # noon: sun at zenith
    assert np.allclose(orbit.sun_body(0, 90), [[-1, 0, 0]])            # then behind (-X)
    assert np.allclose(orbit.sun_body(0, 180), [[0, 0, 1]])            # midnight: below
    assert np.allclose(orbit.sun_body(90, [0, 123]), [[0, 1, 0], [0, 1, 0]])   # +Y side
    s = orbit.sun_body(37, np.linspace(0, 360, 50))
    assert np.allclose(np.linalg.norm(s, axis=1), 1)
    assert np.allclose(np.degrees(np.arcsin(s[:, 1])), 37)            # angle to orbit plane
    env = Environment()
    assert orbit.in_eclipse(env, 0, 180)[0] and not orbit.in_eclipse(env, 0, 0)[0]
    a = 6371e3 + 500e3
    kepler = 2 * math.pi * math.sqrt(a ** 3 / 3.986004418e14)
    assert orbit.orbit_period_s(env) == pytest.approx(kepler)
    assert orbit.orbit_period_s(env) == pytest.approx(5668.1, abs=0.1)          # 94.5 min
    assert precompute.orbit_period_s(env) == orbit.orbit_period_s(env)


@pytest.mark.parametrize('beta', [0, 10, 20, 30, 45, 60, 66, 70, 80, 90])
def test_eclipse_fraction_matches_the_cylindrical_shadow_formula(beta):
    env = Environment()
    angles = (np.arange(36000) + 0.5) / 100.0
    frac = orbit.in_eclipse(env, beta, angles).mean()
    expected = eclipse_fraction_formula(beta)
    assert abs(frac - expected) < 0.005                       # 0.5 % of the period
    assert orbit.eclipse_fraction(env, beta) == pytest.approx(expected, abs=1e-12)
    if expected > 0:                                          # centred at 180 deg
        ecl = angles[orbit.in_eclipse(env, beta, angles)]
        assert abs(ecl.mean() - 180.0) < 0.05


def test_orbit_loads_have_the_eclipse_fraction_and_no_solar_load_in_eclipse():
    sc = zenith_plate()
    for beta in (0.0, 40.0, 75.0, 90.0):
        ol = precompute.orbit_loads(sc, beta, np.arange(720) * 0.5)
        assert abs(ol.eclipse.mean() - eclipse_fraction_formula(beta)) < 0.005
        assert np.all(ol.solar_W[ol.eclipse] == 0.0)
        assert ol.time_s[-1] == pytest.approx(359.5 / 360 * ol.period_s)
    sc = make_spacecraft([rect('plate', (0, 0, 0), (0.2, 0, 0), (0, 0, 0.2))])   # faces -Y
    ol = precompute.orbit_loads(sc, -90.0, [0, 180])                   # sun at -Y all orbit
    assert not ol.eclipse.any()
    assert np.allclose(ol.solar_W[:, 0], 0.5 * S * A_PLATE)


# ----------------------------------------------------------------------------- loads

def test_orbit_average_of_a_zenith_plate_at_beta_0():
    """Lit for |theta| < 90 deg (never in eclipse there); sees no Earth: <Q> = alpha S A / pi."""
    sc = zenith_plate()
    ol = precompute.orbit_loads(sc, 0.0, (np.arange(3600) + 0.5) / 10)
    assert ol.view_factors_earth.max() == 0.0
    assert ol.loads_W.mean() == pytest.approx(0.5 * S * A_PLATE / math.pi, rel=1e-4)


def test_orbit_average_of_a_nadir_plate_at_beta_0():
    """
    Sun on the plate only just before and after the eclipse, Earth IR all orbit.

    <Q> = alpha S A (1 - sin(theta_e)) / pi + eps q_IR A / H^2 (albedo switched off).
    """
    sc = nadir_plate(albedo=0.0)
    env = sc.environment
    theta_e = math.radians(orbit.eclipse_half_angle_deg(env, 0.0))
    big_h = (env.earth_radius_km + env.altitude_km) / env.earth_radius_km
    expected = (0.5 * S * A_PLATE * (1 - math.sin(theta_e)) / math.pi
                + 0.8 * Q_IR * A_PLATE / big_h ** 2)
    ol = precompute.orbit_loads(sc, 0.0, (np.arange(36000) + 0.5) / 100)
    assert ol.loads_W.mean() == pytest.approx(expected, rel=5e-3)
    assert ol.earth_ir_W[0] == pytest.approx(0.8 * Q_IR * A_PLATE / big_h ** 2, rel=5e-3)


def test_albedo_of_a_nadir_plate_under_the_subsolar_point():
    """
    Sun at the zenith: a Lambertian Earth seen by a nadir plate.

    The Earth's radiance is a S cos(lambda) / pi; the integral over the Earth's disc is
    done by quadrature.
    """
    sc = nadir_plate()
    env = sc.environment
    big_h = (env.earth_radius_km + env.altitude_km) / env.earth_radius_km
    rho = math.asin(1 / big_h)
    psi = (np.arange(20000) + 0.5) / 20000 * rho                     # nadir angle
    lam = np.arcsin(np.minimum(big_h * np.sin(psi), 1)) - psi          # Earth central angle
    factor = 2 * np.sum(np.cos(lam) * np.cos(psi) * np.sin(psi)) * rho / len(psi)
    vf = compute_view_factors(sc)
    q = albedo_loads(sc, vf, [[0, 0, -1]])[0, 0]
    assert q == pytest.approx(0.5 * S * 0.3 * A_PLATE * factor, rel=0.01)
    q_night = albedo_loads(sc, vf, [[0, 0, 1]])[0, 0]                 # sun under the Earth
    assert q_night == 0.0
    q_terminator = albedo_loads(sc, vf, [[1, 0, 0]])[0, 0]            # half-lit disc
    assert 0.0 < q_terminator < q


def test_solar_loads_of_two_sided_plates_and_cylinders_follow_projected_area():
    sc = make_spacecraft([rect('array', (0, 0, 0), (0.2, 0, 0), (0, 0.2, 0), sides=2),
                          {'name': 'rod', 'type': 'cylinder', 'material': 'm',
                           'base': [5.0, 0.0, 0.0], 'axis': [0.0, 0.0, 0.5], 'radius': 0.1}])
    sun = np.array([[0, 0, -1], [0, 0, 1], [1, 0, 0], [math.sin(0.3), 0, math.cos(0.3)]])
    q = solar_loads(sc, sun)
    assert q[0, 0] == pytest.approx(0.5 * S * A_PLATE) and q[1, 0] == q[0, 0]   # both sides
    assert q[2, 0] == pytest.approx(0.0, abs=1e-12)                              # edge-on
    assert q[2, 1] == pytest.approx(0.5 * S * 2 * 0.1 * 0.5)                     # 2 r L
    assert q[3, 1] == pytest.approx(0.5 * S * 2 * 0.1 * 0.5 * math.sin(0.3))
    assert q[0, 1] == pytest.approx(0.0, abs=1e-12)                              # along axis


# ----------------------------------------------------------------------------- precompute API

def test_view_factors_cached_in_memory_and_on_disk():
    sc = nadir_plate()
    vf = precompute.view_factors(sc, n_rays=512)
    assert precompute.last_status['view_factors'] == 'computed'
    files = list(precompute.cache_dir().glob('viewfactors-*.npz'))
    assert len(files) == 1
    assert precompute.view_factors(sc, n_rays=512) is vf
    precompute.clear_memory_cache()
    again = precompute.view_factors(sc, n_rays=512)
    assert precompute.last_status['view_factors'] == 'disk'
    for k in ('F', 'F_space', 'A_rad', 'F_earth', 'earth_weights'):
        assert np.array_equal(getattr(again, k), getattr(vf, k))
    assert again.stderr_max == vf.stderr_max and again.n_rays == 512
    files[0].write_bytes(b'corrupt')                       # a bad file is recomputed
    precompute.clear_memory_cache()
    with pytest.warns(RuntimeWarning):
        precompute.view_factors(sc, n_rays=512)
    assert precompute.last_status['view_factors'] == 'computed'
    other = precompute.view_factors(nadir_plate(altitude_km=800.0), n_rays=512)
    assert other.F_earth[0] != vf.F_earth[0]               # the environment is in the key


def test_loads_at_is_consistent_with_orbit_loads():
    sc = nadir_plate()
    q, ecl = precompute.loads_at(sc, 20.0, 37.25)
    assert q.shape == (1,) and ecl is False
    ol = precompute.orbit_loads(sc, 20.0, [37.25, 180.0, 397.25])
    assert np.allclose(ol.loads_W[0], q, rtol=0, atol=1e-12)
    assert np.allclose(ol.loads_W[2], q, rtol=0, atol=1e-12)            # periodic
    assert ol.eclipse.tolist() == [False, True, False]
    assert precompute.loads_at(sc, 20.0, 180.0)[1] is True
    with pytest.raises(ValueError):
        precompute.loads_at(sc, 120.0, 0.0)
    with pytest.raises(ValueError):
        precompute.orbit_loads(sc, 0.0, [float('nan')])


def _cli(*args, env_cache):
    """Run the CLI with its own view-factor cache (no time limit, as before)."""
    return run_cli(*args, env=dict(os.environ, THERMAL_PIML_CACHE=str(env_cache)), timeout=None)


def plate_file(tmp_path, dense: int):
    """Write a one-plate spacecraft file (0.2 m square, two-sided), ``dense`` nodes per side."""
    sc_file = tmp_path / 'plate.yaml'
    sc_file.write_text(
        'name: plate\n'
        'materials: {m: {emissivity: 0.8, absorptivity: 0.5, specific_heat: 900.0,\n'
        '                conductivity: 100.0, density: 2700.0, thickness: 0.002}}\n'
        'surfaces:\n'
        '  - {name: plate, type: rectangle, material: m, origin: [0, 0, 0],\n'
        '     u: [0.2, 0, 0], v: [0, 0.2, 0], sides: 2}\n'
        f'node_limits: {{dense: {dense}, min: 1, max: {dense}, kappa_lower: 1, '
        f'kappa_upper: {dense * dense}}}\n')
    return sc_file


def test_precompute_writes_every_array_and_then_hits_the_disk_cache(tmp_path):
    sc_file = plate_file(tmp_path, 3)
    out = tmp_path / 'out.npz'
    cache = tmp_path / 'cache'
    r = _cli('precompute', '--spacecraft', sc_file, '--rays', 256, '--samples', 24,
             '--beta', 30, '--out', out, '--no-progress', env_cache=cache)
    assert r.returncode == 0, r.stderr
    assert 'standard error' in r.stdout and 'computed in' in r.stdout
    z = np.load(out)
    for key, shape in [('surface_names', (1,)), ('areas_m2', (9,)), ('view_factors', (9, 9)),
                       ('view_factors_space', (9,)), ('view_factors_earth', (24, 9)),
                       ('loads_W', (24, 9)), ('orbit_angle_deg', (24,)), ('time_s', (24,)),
                       ('eclipse', (24,))]:
        assert z[key].shape == shape, key
    assert z['surface_names'][0] == 'plate'
    assert z['areas_m2'].sum() == pytest.approx(2 * 0.04)              # A_rad: both sides
    assert z['eclipse'].dtype == bool
    r = _cli('precompute', '--spacecraft', sc_file, '--rays', 256, '--samples', 24,
             '--beta', 30, env_cache=cache)
    assert r.returncode == 0 and r.stdout.count('cache hit (disk)') == 2


@pytest.mark.parametrize('args,message', [
    (['--spacecraft', 'no/such/file.yaml'], 'no/such/file.yaml'),
    (['--samples', '-3'], '--samples'),
    (['--rays', '0'], '--rays'),
    (['--beta', '95'], '--beta'),
])
def test_precompute_refuses_bad_input_in_one_line(tmp_path, args, message):
    out = tmp_path / 'out.npz'
    r = _cli('precompute', *args, '--out', out, env_cache=tmp_path / 'cache')
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and 'error' in lines[0] and message in lines[0]
    assert not out.exists()


def test_precompute_refuses_an_invalid_spacecraft(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text((ROOT / 'config' / 'spacecraft.yaml').read_text().replace(
        'radius: 0.10', 'radius: -0.10'))
    out = tmp_path / 'out.npz'
    r = _cli('precompute', '--spacecraft', bad, '--out', out, env_cache=tmp_path / 'c')
    assert r.returncode == 2 and 'protrusion' in r.stderr and 'radius' in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()


def test_plot_loads_writes_a_png_and_refuses_bad_betas(tmp_path):
    sc_file = plate_file(tmp_path, 2)
    png = tmp_path / 'loads.png'
    r = _cli('plot-loads', '--spacecraft', sc_file, '--rays', 256, '--betas', '0,45',
             '--out', png, env_cache=tmp_path / 'cache')
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    r = _cli('plot-loads', '--spacecraft', sc_file, '--betas', '0,x', '--out', png,
             env_cache=tmp_path / 'cache')
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1

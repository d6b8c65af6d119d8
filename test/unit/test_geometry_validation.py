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

"""Self-shadowing, occlusion and the validation of spacecraft geometry (issue 3)."""
import copy
import math
import subprocess
import sys

from helpers import cyl, default_data, make_spacecraft, rect
import numpy as np
import pytest
from thermal_piml_ros.geometry import orbit
from thermal_piml_ros.geometry.spacecraft import SpacecraftError
from thermal_piml_ros.geometry.spacecraft_parser import (DEFAULT_SPACECRAFT, load_spacecraft,
                                                         parse_spacecraft)
from thermal_piml_ros.radiation.environment_loads import lit_fractions, solar_loads
from thermal_piml_ros.radiation.view_factors import compute_view_factors
import yaml

ROOT = DEFAULT_SPACECRAFT.parent.parent
S = 1361.0


def with_surface(data, name, **changes):
    data = copy.deepcopy(data)
    for s in data['surfaces']:
        if s['name'] == name:
            s.update(changes)
    return data


# ----------------------------------------------------------------------------- occlusion

def test_a_plate_hidden_behind_another_gets_no_direct_solar():
    # both face the zenith (-Z); the big one is 0.5 m further up and covers the small one
    sc = make_spacecraft([rect('cover', (-0.5, -0.5, -0.5), (0, 1, 0), (1, 0, 0)),
                          rect('hidden', (-0.2, -0.2, 0.0), (0, 0.4, 0), (0.4, 0, 0))])
    q = solar_loads(sc, [[0, 0, -1], np.array([0.3, 0, -1]) / np.hypot(0.3, 1), [0, 0, 1]])
    assert q[0, 0] == pytest.approx(0.5 * S * 1.0)          # the cover: fully lit
    assert q[0, 1] == 0.0 and q[1, 1] == 0.0                 # the hidden plate: nothing
    assert q[2].sum() == 0.0                                 # sun behind both
    # sun low enough to pass under the cover's edge: the hidden plate is lit
    assert solar_loads(sc, np.array([[1, 0, -0.2]]) / np.hypot(1, 0.2))[0, 1] > 0.0
    # and the cover blocks the hidden plate's view of space upwards
    vf = compute_view_factors(sc, n_rays=4096)
    assert vf.F_blocked[1] > 0.3 and vf.F[1, 0] == 0.0       # sees only the cover's back


def test_protrusion_shadow_on_the_optical_bench():
    """
    Sun 15 deg above the bench plane from +X: the protrusion shadows a strip behind it.

    The protrusion (r = 0.1 m, 0.4 m tall, centred on the bench) shadows the strip
    |y| < 0.1 m behind it (x < -0.1 m) to the bench edge (the shadow is
    0.4 / tan 15 deg = 1.5 m long).
    """
    sc = load_spacecraft()
    e = math.radians(15.0)
    sun = np.array([[math.cos(e), 0.0, math.sin(e)]])
    bench = sc.surface_names.index('optical_bench')
    sl = sc.dense_slices()[bench]
    q = solar_loads(sc, sun)[0, sl].reshape(10, 10)          # [i along x, j along y]
    full = sc.materials['optical_bench'].absorptivity * S * (1.0 * 0.8 / 100) * math.sin(e)
    shadow = q[0:4, 4:6]                                     # x in [-0.5, -0.1], |y| < 0.08
    assert np.all(shadow == 0.0)
    assert np.allclose(q[:, 0:2], full) and np.allclose(q[6:, :], full)   # lit parts
    partial = q[0:4, 3]                                      # y in [-0.16, -0.08]: 1/4 shaded
    assert np.all((partial > 0.5 * full) & (partial < 0.95 * full))
    assert q.sum() < 0.97 * 100 * full                       # the shadow costs power
    # the same geometry reached through the orbit: beta 0, orbit angle 255 deg
    s = orbit.sun_body(0.0, 255.0)
    assert np.allclose(s, sun, atol=1e-12)
    assert not orbit.in_eclipse(sc.environment, 0.0, 255.0)[0]
    # mirrored sun from -X: the shadow falls on the other half
    q2 = solar_loads(sc, sun * [-1, 1, 1])[0, sl].reshape(10, 10)
    assert np.all(q2[6:10, 4:6] == 0.0) and np.allclose(q2[0:4, 4:6], full)


def test_the_box_shadows_the_root_of_a_solar_array():
    """
    Sun from +Y, 30 deg below the array plane (on its nadir side): the box shades the array.

    The lower half of the box shades solar_array_2 out to
    |y| = 0.4 + 0.4 / tan 30 deg = 1.09 m.
    """
    sc = load_spacecraft()
    names = sc.surface_names
    e = math.radians(30.0)
    lf = lit_fractions(sc, [[0.0, math.cos(e), math.sin(e)]])[0]
    arr = lf[sc.dense_slices()[names.index('solar_array_2')]].reshape(10, 10)  # [x, y]
    assert np.all(arr[:, 7:] == 0.0)                 # root, |y| < 1.06 m: in the shadow
    assert np.all(arr[:, :2] == 1.0)                 # tip: fully lit
    edge = arr[[0, 1, 2, 7, 8, 9], 6]                # the shadow edge crosses this row ...
    assert np.all((edge > 0) & (edge < 1))
    assert np.all(arr[4:6, 4:7] == 0.0)              # ... and the protrusion's shadow its middle
    assert lf[sc.dense_slices()[names.index('main_4')]].max() == 0.0    # faces away
    assert lf[sc.dense_slices()[names.index('solar_array_1')]].min() == 1.0   # sunward


# ----------------------------------------------------------------------------- validation

@pytest.mark.parametrize('name,changes,key', [
    ('main_1', {'u': [0.0, 0.0, 0.0]}, 'main_1'),
    ('main_1', {'v': [0.0, 0.0, 0.0]}, 'zero'),
    ('main_2', {'v': [0.0, 0.0, 1.6]}, 'parallel'),                 # v parallel to u
    ('protrusion', {'radius': 0.0}, 'radius'),
    ('protrusion', {'axis': [0.0, 0.0, 0.0]}, 'axis'),
    ('gimbal_1', {'radius': -0.05}, 'gimbal_1'),
])
def test_degenerate_surfaces_are_refused(name, changes, key):
    with pytest.raises(SpacecraftError) as err:
        parse_spacecraft(with_surface(default_data(), name, **changes))
    assert name in str(err.value) and key in str(err.value)


def test_default_spacecraft_with_its_touching_parts_is_valid():
    sc = load_spacecraft()             # gimbals touch box and arrays; protrusion on bench
    assert len(sc.surfaces) == 11


def test_crossing_rectangles_are_refused():
    a = rect('a', (0, 0, 0), (1, 0, 0), (0, 1, 0))
    b = rect('b', (0.5, 0.2, -0.5), (0, 0.5, 0), (0, 0, 1))          # through a's middle
    with pytest.raises(SpacecraftError, match=r'\(a\).*\(b\).*pass through'):
        make_spacecraft([a, b])
    # the same plate standing on a (T junction), on a's edge, or beside it is fine
    make_spacecraft([a, rect('b', (0.5, 0.2, 0), (0, 0.5, 0), (0, 0, 1))])
    make_spacecraft([a, rect('b', (1.0, 0.2, -0.5), (0, 0.5, 0), (0, 0, 1))])
    make_spacecraft([a, rect('b', (1.2, 0.2, -0.5), (0, 0.5, 0), (0, 0, 1))])
    # an L-shaped pair sharing an edge, and coplanar neighbours sharing an edge
    make_spacecraft([a, rect('b', (0, 0, 0), (0, 1, 0), (0, 0, 1))])
    make_spacecraft([a, rect('b', (1, 0, 0), (1, 0, 0), (0, 1, 0))])
    with pytest.raises(SpacecraftError, match='pass through'):      # coplanar overlap
        make_spacecraft([a, rect('b', (0.5, 0.5, 0), (1, 0, 0), (0, 1, 0))])


def test_a_cylinder_through_a_rectangle_is_refused():
    data = with_surface(default_data(), 'protrusion', base=[0.0, 0.0, 0.2])   # pokes into box
    with pytest.raises(SpacecraftError) as err:
        parse_spacecraft(data)
    assert 'protrusion' in str(err.value) and 'pass through' in str(err.value)
    # a gimbal reaching into its array (the axis lies in the array's plane)
    data = with_surface(default_data(), 'gimbal_1', axis=[0.0, 0.5, 0.0])
    with pytest.raises(SpacecraftError, match=r'solar_array_1.*gimbal_1|gimbal_1.*solar_array_1'):
        parse_spacecraft(data)
    plate = rect('plate', (0, 0, 0), (1, 0, 0), (0, 1, 0))
    with pytest.raises(SpacecraftError, match='pass through'):       # tilted, through
        make_spacecraft([plate, cyl('rod', (0.5, 0.5, -0.3), (0.2, 0, 0.6), 0.05)])
    make_spacecraft([plate, cyl('rod', (0.5, 0.5, 0), (0, 0, 0.6), 0.05)])      # stands on it
    with pytest.raises(SpacecraftError):     # tilted on its base: half the rim dips through
        make_spacecraft([plate, cyl('rod', (0.5, 0.5, 0), (0.2, 0, 0.6), 0.05)])
    make_spacecraft([plate, cyl('rod', (0.2, 0.5, 0.05), (0.5, 0, 0), 0.05)])   # lies on it
    make_spacecraft([plate, cyl('rod', (1.2, 0.5, -0.3), (0, 0, 0.6), 0.05)])   # beside it


def test_crossing_cylinders_are_refused():
    a = cyl('a', (0, 0, 0), (1, 0, 0), 0.1)
    with pytest.raises(SpacecraftError, match=r'\(a\).*\(b\)'):
        make_spacecraft([a, cyl('b', (0.5, -0.5, 0.05), (0, 1, 0), 0.1)])
    make_spacecraft([a, cyl('b', (1, 0, 0), (1, 0, 0), 0.1)])             # end to end
    make_spacecraft([a, cyl('b', (0.5, -0.5, 0.2), (0, 1, 0), 0.1)])      # crossing, touching


def test_precompute_refuses_intersecting_geometry(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(with_surface(default_data(), 'protrusion',
                                                base=[0.0, 0.0, 0.2])))
    out = tmp_path / 'out.npz'
    r = subprocess.run([sys.executable, '-m', 'thermal_piml_ros.cli', 'precompute',
                        '--spacecraft', str(path), '--out', str(out)], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and 'protrusion' in r.stderr
    assert not out.exists()


def test_plot_geometry_writes_a_png_and_needs_an_orbit_angle_with_beta(tmp_path):
    png = tmp_path / 'geometry.png'
    r = subprocess.run([sys.executable, '-m', 'thermal_piml_ros.cli', 'plot-geometry',
                        '--out', str(png), '--beta', '30', '--orbit-angle', '200'], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    r = subprocess.run([sys.executable, '-m', 'thermal_piml_ros.cli', 'plot-geometry',
                        '--out', str(png), '--beta', '30'], cwd=ROOT, capture_output=True,
                       text=True)
    assert r.returncode == 2 and 'orbit-angle' in r.stderr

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
Monte Carlo view factors against closed forms (issue 3), at the default ray count.

The closed-form cases use one node per surface (``dense: 1``), so even the
default ray count (``DEFAULT_RAYS`` per node) is cheap.
"""
import math

from helpers import cyl, make_spacecraft, rect
import numpy as np
import pytest

from thermal_piml_ros.geometry import orbit
from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
from thermal_piml_ros.radiation.view_factors import (compute_view_factors, DEFAULT_RAYS,
                                                     EARTH_AZIMUTHS, EARTH_RINGS,
                                                     surface_view_factors)

TOL = 0.01          # closed-form agreement required at the default ray count


# ----------------------------------------------------------------------------- closed forms

def parallel_rectangles(a, b, c):
    """Howell C-11: identical coaxial parallel rectangles a x b at distance c."""
    x, y = a / c, b / c
    return 2.0 / (math.pi * x * y) * (
        math.log(math.sqrt((1 + x * x) * (1 + y * y) / (1 + x * x + y * y)))
        + x * math.sqrt(1 + y * y) * math.atan(x / math.sqrt(1 + y * y))
        + y * math.sqrt(1 + x * x) * math.atan(y / math.sqrt(1 + x * x))
        - x * math.atan(x) - y * math.atan(y))


def perpendicular_rectangles(l_common, w, h):
    """Howell C-14: from rectangle l x w to rectangle l x h sharing the edge of length l."""
    W, H = w / l_common, h / l_common
    r = W * W + H * H
    log = math.log((1 + W * W) * (1 + H * H) / (1 + r)
                   * (W * W * (1 + r) / ((1 + W * W) * r)) ** (W * W)
                   * (H * H * (1 + r) / ((1 + H * H) * r)) ** (H * H))
    return (W * math.atan(1 / W) + H * math.atan(1 / H)
            - math.sqrt(r) * math.atan(1 / math.sqrt(r)) + 0.25 * log) / (math.pi * W)


def plate_to_sphere(big_h, tilt):
    """
    Return the view factor of a differential plate to a sphere.

    ``big_h`` = centre distance / radius, ``tilt`` = angle between the plate normal and the
    direction to the centre (rad).
    """
    if tilt <= math.acos(1 / big_h):
        return math.cos(tilt) / big_h ** 2
    if tilt >= math.pi / 2 + math.asin(1 / big_h):
        return 0.0
    s = math.sqrt(big_h ** 2 - 1)
    return (0.5 - math.asin(s / (big_h * math.sin(tilt))) / math.pi
            + (math.cos(tilt) * math.acos(-s / math.tan(tilt))
               - s * math.sqrt(1 - big_h ** 2 * math.cos(tilt) ** 2)) / (math.pi * big_h ** 2))


def parallel_cylinders(radius, centre_distance):
    """Two infinitely long parallel cylinders of equal radius (2D closed form)."""
    x = centre_distance / (2 * radius)
    return (math.sqrt(x * x - 1) + math.asin(1 / x) - x) / math.pi


# ----------------------------------------------------------------------------- tests

@pytest.mark.parametrize('a,b,c', [(1.0, 1.0, 1.0), (1.0, 1.0, 0.5), (1.0, 2.0, 1.5)])
def test_coaxial_parallel_rectangles_match_closed_form(a, b, c):
    sc = make_spacecraft([rect('bottom', (0, 0, 0), (a, 0, 0), (0, b, 0)),      # faces +Z
                          rect('top', (0, 0, c), (0, b, 0), (a, 0, 0))])         # faces -Z
    vf = compute_view_factors(sc)
    assert vf.n_rays == DEFAULT_RAYS
    expected = parallel_rectangles(a, b, c)
    assert abs(vf.F[0, 1] - expected) < TOL
    assert abs(vf.F[1, 0] - expected) < TOL
    assert vf.stderr_max < TOL / 2


@pytest.mark.parametrize('l_common,w,h', [(1.0, 1.0, 1.0), (1.0, 0.5, 2.0), (2.0, 1.0, 0.5)])
def test_perpendicular_rectangles_with_common_edge_match_closed_form(l_common, w, h):
    # floor: x in [0, w], y in [0, l], facing +Z; wall at x = 0: z in [0, h], facing +X
    sc = make_spacecraft([rect('floor', (0, 0, 0), (w, 0, 0), (0, l_common, 0)),
                          rect('wall', (0, 0, 0), (0, l_common, 0), (0, 0, h))])
    vf = compute_view_factors(sc)
    assert abs(vf.F[0, 1] - perpendicular_rectangles(l_common, w, h)) < TOL
    assert abs(vf.F[1, 0] - perpendicular_rectangles(l_common, h, w)) < TOL


@pytest.mark.parametrize('tilt_deg', [0.0, 30.0, 60.0, 90.0, 120.0, 150.0, 170.0])
def test_tilted_plate_to_earth_sphere_matches_closed_form(tilt_deg):
    t = math.radians(tilt_deg)
    normal = np.array([math.sin(t), 0.0, math.cos(t)])      # nadir is +Z
    u = np.array([0.0, 0.2, 0.0])
    v = 0.2 * np.cross(normal, u / 0.2)
    sc = make_spacecraft([rect('plate', (0, 0, 0), u, v)])
    env = sc.environment
    big_h = (env.earth_radius_km + env.altitude_km) / env.earth_radius_km
    vf = compute_view_factors(sc)
    assert abs(vf.F_earth[0] - plate_to_sphere(big_h, t)) < TOL
    assert vf.F_space[0] == pytest.approx(1.0)          # nothing else to see
    assert abs(vf.earth_weights.sum() - vf.F_earth[0]) < 1e-12


def test_nadir_plate_earth_view_factor_follows_the_altitude():
    sc = make_spacecraft([rect('nadir_plate', (0, 0, 0), (0.2, 0, 0), (0, 0.2, 0))],
                         altitude_km=2000.0)
    big_h = (6371.0 + 2000.0) / 6371.0
    assert abs(compute_view_factors(sc).F_earth[0] - 1.0 / big_h ** 2) < TOL


def test_parallel_cylinders_match_closed_form():
    r, d, length = 0.1, 0.3, 10.0       # long: the 2D formula applies (end loss < 0.3 %)
    sc = make_spacecraft([cyl('a', (0, 0, 0), (0, length, 0), r),
                          cyl('b', (d, 0, 0), (0, length, 0), r)])
    vf = compute_view_factors(sc)
    expected = parallel_cylinders(r, d)
    assert abs(vf.F[0, 1] - expected) < TOL
    assert abs(vf.F[1, 0] - expected) < TOL


def test_closed_box_inside_is_an_enclosure():
    """Six inward-facing unit-cube faces: nothing escapes, the catalogue values hold."""
    ex, ey, ez = (1, 0, 0), (0, 1, 0), (0, 0, 1)
    faces = [rect('z0', (0, 0, 0), ex, ey), rect('z1', (0, 0, 1), ey, ex),
             rect('x0', (0, 0, 0), ey, ez), rect('x1', (1, 0, 0), ez, ey),
             rect('y0', (0, 0, 0), ez, ex), rect('y1', (0, 1, 0), ex, ez)]
    sc = make_spacecraft(faces)
    centre = np.array([0.5, 0.5, 0.5])
    for s in sc.surfaces:                     # u x v points into the cube
        assert (centre - np.asarray(s.origin)) @ s.normal > 0
    vf = compute_view_factors(sc)
    assert vf.F_space.max() < 1e-3
    assert vf.F_earth.max() < 1e-3
    assert abs(vf.F[0, 1] - parallel_rectangles(1, 1, 1)) < TOL          # opposite
    assert abs(vf.F[0, 2] - perpendicular_rectangles(1, 1, 1)) < TOL     # adjacent
    assert np.all(np.diag(vf.F) == 0.0)


def test_summation_rule_reciprocity_and_bounds_on_the_default_geometry(tmp_path):
    data = load_spacecraft().source
    text = open(data).read().replace('dense: 10, min: 2, max: 10', 'dense: 3, min: 2, max: 3')
    path = tmp_path / 'coarse.yaml'
    path.write_text(text)
    sc = load_spacecraft(path)
    vf = compute_view_factors(sc, n_rays=2048, seed=3)
    a = vf.A_rad
    assert np.abs(vf.F.sum(axis=1) + vf.F_space - 1.0).max() < 1e-12
    g = a[:, None] * vf.F
    assert np.abs(g - g.T).max() <= 1e-12 * g.max()
    assert vf.F.min() >= 0.0 and vf.F_space.min() >= 0.0
    assert np.all(vf.F_earth <= vf.F_space + 1e-15)
    assert vf.reciprocity_error < 0.01             # raw estimates nearly reciprocal already
    # a plane and the outside of a cylinder cannot see themselves
    surf = np.repeat(np.arange(len(sc.surfaces)), np.diff(sc.offsets(sc.dense_nodalization)))
    assert np.all(vf.F[surf[:, None] == surf[None, :]] == 0.0)
    # the zenith face and the +/-X faces see nothing of the spacecraft
    fs = surface_view_factors(sc, vf)
    names = sc.surface_names
    for name in ('main_1', 'main_2', 'main_5'):
        assert fs[names.index(name)].sum() == 0.0
    # the protrusion sees the bench, the bench the protrusion, reciprocally
    i, j = names.index('protrusion'), names.index('optical_bench')
    assert fs[i, j] > 0.2
    # the zenith face sees no Earth; the nadir bench sees mostly Earth
    sl = sc.dense_slices()
    assert vf.F_earth[sl[names.index('main_5')]].max() == 0.0
    assert vf.F_earth[sl[j]].mean() > 0.6


def test_view_factors_are_reproducible_for_a_seed_and_vary_with_it():
    sc = make_spacecraft([rect('bottom', (0, 0, 0), (1, 0, 0), (0, 1, 0)),
                          rect('top', (0, 0, 1), (0, 1, 0), (1, 0, 0))])
    a = compute_view_factors(sc, n_rays=1000, seed=5)
    b = compute_view_factors(sc, n_rays=1000, seed=5)
    c = compute_view_factors(sc, n_rays=1000, seed=6)
    assert np.array_equal(a.F, b.F)
    assert not np.array_equal(a.F, c.F)
    assert abs(a.F[0, 1] - c.F[0, 1]) < 4 * a.stderr_max


def test_earth_bins_cover_the_disc():
    sc = make_spacecraft([rect('plate', (0, 0, 0), (0.2, 0, 0), (0, 0.2, 0))])
    vf = compute_view_factors(sc, n_rays=4096)
    n = vf.earth_normals
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    lam = np.arccos(-n[:, 2])        # central angle from the sub-satellite point
    assert lam.max() < orbit.limb_central_angle_rad(sc.environment)
    rings = vf.earth_weights.reshape(EARTH_RINGS, EARTH_AZIMUTHS).sum(axis=1)
    assert np.all(rings > 0)                     # every ring out to the limb is reached

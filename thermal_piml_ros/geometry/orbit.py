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
Circular-orbit geometry in the nadir-pointing body frame.

Conventions (also in docs/radiation_environment.md):

* Body frame: +X along the velocity, +Z to nadir (the Earth's centre is always
  at +Z), +Y = Z x X along the orbit-normal axis. This is the right-handed LVLH
  frame, so +Y points *opposite* to the orbital angular momentum r x v.
* beta (deg) is the angle between the sun vector and the orbit plane; beta > 0
  puts the sun on the +Y side of the body.
* The orbit angle theta (deg) is measured in the orbit plane from the point of
  the orbit closest to the sun (orbit noon: the sun is as high above the local
  horizon as it gets); the eclipse, if any, is centred at theta = 180 deg.
  Time since noon is ``time_s = theta / 360 * period``.

In the body frame the sun unit vector is therefore::

    s = (-cos(beta) sin(theta), sin(beta), -cos(beta) cos(theta))

(at noon with beta = 0 the sun is at the zenith, -Z; just after noon it falls
behind the spacecraft, -X).

Eclipse: the Earth's cylindrical shadow (the sun is far away and the penumbra
at LEO is a few seconds). The spacecraft is in eclipse when it is on the night
side (``cos(beta) cos(theta) < 0``) and its distance from the Earth-sun line is
below the Earth's radius.
"""
from __future__ import annotations

import math

import numpy as np

from thermal_piml_ros.geometry.spacecraft import Environment

MU_EARTH = 3.986004418e14        # m^3/s^2, Earth's gravitational parameter (settable per call)
NADIR_BODY = np.array([0.0, 0.0, 1.0])


def orbit_radius_m(env: Environment) -> float:
    return (env.earth_radius_km + env.altitude_km) * 1e3


def orbit_period_s(env: Environment, mu: float = MU_EARTH) -> float:
    """Period of the circular orbit at ``env.altitude_km``, s (Kepler's third law)."""
    a = orbit_radius_m(env)
    return float(2.0 * math.pi * math.sqrt(a ** 3 / mu))


def time_s(env: Environment, orbit_angle_deg, mu: float = MU_EARTH) -> np.ndarray:
    """Time since orbit noon, s, for orbit angles in degrees."""
    return np.asarray(orbit_angle_deg, float) / 360.0 * orbit_period_s(env, mu)


def sun_body(beta_deg: float, orbit_angle_deg) -> np.ndarray:
    """(M, 3) unit sun vectors in the body frame for orbit angles (M,) in degrees."""
    b = math.radians(float(beta_deg))
    th = np.radians(np.atleast_1d(np.asarray(orbit_angle_deg, float)))
    return np.stack([-math.cos(b) * np.sin(th), np.full_like(th, math.sin(b)),
                     -math.cos(b) * np.cos(th)], axis=1)


def in_eclipse(env: Environment, beta_deg: float, orbit_angle_deg) -> np.ndarray:
    """(M,) bool: inside the Earth's cylindrical shadow."""
    b = math.radians(float(beta_deg))
    th = np.radians(np.atleast_1d(np.asarray(orbit_angle_deg, float)))
    c = math.cos(b) * np.cos(th)                 # r_hat . s_hat
    ratio = env.earth_radius_km / (env.earth_radius_km + env.altitude_km)
    return (c < 0.0) & (1.0 - c * c < ratio * ratio)


def eclipse_half_angle_deg(env: Environment, beta_deg: float) -> float:
    """Half-width of the eclipse in orbit angle, deg (0 when the orbit is never shadowed)."""
    r, h = env.earth_radius_km, env.altitude_km
    cb = math.cos(math.radians(float(beta_deg)))
    if cb <= 0.0:
        return 0.0
    x = math.sqrt(h * h + 2.0 * r * h) / ((r + h) * cb)
    return math.degrees(math.acos(x)) if x < 1.0 else 0.0


def eclipse_fraction(env: Environment, beta_deg: float) -> float:
    """
    Return the analytic fraction of the period in the cylindrical shadow.

    ``acos(sqrt(h^2 + 2 R h) / ((R + h) cos beta)) / pi`` where defined, else 0.
    """
    return eclipse_half_angle_deg(env, beta_deg) / 180.0


def earth_half_angle_rad(env: Environment) -> float:
    """Angular radius of the Earth seen from the orbit, rad (asin(R / (R + h)))."""
    return math.asin(env.earth_radius_km / (env.earth_radius_km + env.altitude_km))


def limb_central_angle_rad(env: Environment) -> float:
    """Earth central angle from the sub-satellite point to the visible horizon, rad."""
    return math.acos(env.earth_radius_km / (env.earth_radius_km + env.altitude_km))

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
`thermal-piml precompute`: view factors and orbit loads of a spacecraft, cached to disk.

``--out FILE.npz`` also writes them (SPEC section 9 keys, plus a few extras):
surface_names (S,), areas_m2 (N) = A_rad (radiating area: node area times sides
for rectangles, lateral area for cylinders; the area the view factors are
relative to), view_factors (N, N), view_factors_space (N,),
view_factors_earth (M, N), loads_W (M, N), orbit_angle_deg (M,), time_s (M,),
eclipse (M,); extras: node_surface (N,), beta_deg, period_s, sun_body (M, 3),
solar_W, albedo_W (M, N), earth_ir_W (N,), view_factors_blocked (N,), n_rays,
seed, stderr_max.
"""
from __future__ import annotations

import time

import numpy as np

from thermal_piml_ros.cli.common import add_spacecraft_argument, spacecraft_from
from thermal_piml_ros.common.io_utils import atomic_path
from thermal_piml_ros.common.validation import check_beta
from thermal_piml_ros.radiation.view_factors import node_surface


def add_arguments(p) -> None:
    add_spacecraft_argument(p)
    p.add_argument('--beta', type=float, default=0.0, metavar='DEG',
                   help='beta angle of the orbit, deg, -90..90 (default: 0)')
    p.add_argument('--samples', type=int, default=360, metavar='M',
                   help='orbit positions, evenly spaced from orbit noon (default: 360)')
    p.add_argument('--rays', type=int, default=None, metavar='N',
                   help='Monte Carlo rays per dense node (default: the package default, '
                        'thermal_piml_ros.viewfactors.DEFAULT_RAYS)')
    p.add_argument('--seed', type=int, default=0, metavar='S', help='random seed (default: 0)')
    p.add_argument('--out', default=None, metavar='FILE.npz',
                   help='also write the results to this .npz file')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')


def _check(args) -> None:
    if args.samples is None or args.samples < 1:
        raise ValueError(f'--samples must be >= 1, got {args.samples}')
    if args.rays is not None and args.rays < 1:
        raise ValueError(f'--rays must be >= 1, got {args.rays}')
    if args.seed < 0:
        raise ValueError(f'--seed must be >= 0, got {args.seed}')
    check_beta(args.beta, '--beta')


def _status(name: str, status: dict, seconds: float) -> str:
    how = status.get(name, 'computed')
    return f'computed in {seconds:.1f} s' if how == 'computed' else f'cache hit ({how})'


def run(args) -> int:
    _check(args)
    t_start = time.perf_counter()
    sc = spacecraft_from(args.spacecraft)
    from thermal_piml_ros.common.paths import cache_dir
    from thermal_piml_ros.radiation import cache as precompute
    from thermal_piml_ros.radiation.cache import last_status, orbit_loads, view_factors
    n_nodes = sc.n_dense
    print(f'spacecraft: {sc.name} ({sc.source}), {len(sc.surfaces)} surfaces, '
          f'{n_nodes} dense nodes; cache: {cache_dir()}')

    t0 = time.perf_counter()
    vf = view_factors(sc, n_rays=args.rays, seed=args.seed, progress=not args.no_progress)
    t_vf = time.perf_counter() - t0
    print(f'view factors: {vf.n_rays} rays per node ({vf.n_rays * n_nodes / 1e6:.1f} M rays), '
          f'seed {vf.seed}; standard error per entry <= {vf.stderr_max:.4f} '
          f'(sqrt(F(1-F)/n), rms {vf.stderr_rms:.4f}); raw surface reciprocity error '
          f'{vf.reciprocity_error:.1e}; '
          f'{_status("view_factors", last_status, t_vf)}')

    t0 = time.perf_counter()
    angles = np.arange(args.samples) * 360.0 / args.samples
    ol = orbit_loads(sc, args.beta, angles, n_rays=args.rays, seed=args.seed,
                     progress=not args.no_progress)
    t_ol = time.perf_counter() - t0
    print(f'orbit loads: beta {ol.beta_deg:g} deg, {args.samples} positions over '
          f'T = {ol.period_s:.1f} s, eclipse {100 * ol.eclipse.mean():.1f}% of the samples; '
          f'orbit-mean absorbed {ol.loads_W.sum(1).mean():.1f} W (solar '
          f'{ol.solar_W.sum(1).mean():.1f}, albedo {ol.albedo_W.sum(1).mean():.1f}, '
          f'Earth IR {ol.earth_ir_W.sum():.1f}); {_status("loads", last_status, t_ol)}')

    if args.out:
        arrays = {
            'surface_names': np.array(sc.surface_names), 'areas_m2': vf.A_rad,
            'view_factors': vf.F, 'view_factors_space': vf.F_space,
            'view_factors_earth': np.ascontiguousarray(ol.view_factors_earth),
            'loads_W': ol.loads_W, 'orbit_angle_deg': ol.orbit_angle_deg, 'time_s': ol.time_s,
            'eclipse': ol.eclipse, 'node_surface': node_surface(sc), 'beta_deg': ol.beta_deg,
            'period_s': ol.period_s, 'sun_body': ol.sun_body, 'solar_W': ol.solar_W,
            'albedo_W': ol.albedo_W, 'earth_ir_W': ol.earth_ir_W,
            'view_factors_blocked': vf.F_blocked, 'n_rays': vf.n_rays, 'seed': vf.seed,
            'stderr_max': vf.stderr_max, 'cache_version': precompute.CACHE_VERSION}
        with atomic_path(args.out) as tmp:
            with open(tmp, 'wb') as f:
                np.savez(f, **arrays)
        print(f'wrote {args.out}')
    print(f'total {time.perf_counter() - t_start:.2f} s')
    return 0

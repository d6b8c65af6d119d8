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
`thermal-piml plot-loads`: absorbed loads per surface against orbit angle (PNG).

One panel per beta angle; one line per surface (sum over its dense nodes, W)
plus the spacecraft total; the eclipse is shaded. Loads come from the cached
precompute (:func:`thermal_piml_ros.radiation.cache.orbit_loads`).
"""
from __future__ import annotations

import math

import numpy as np

from thermal_piml_ros.cli.common import add_spacecraft_argument, spacecraft_from
from thermal_piml_ros.common.io_utils import atomic_path
from thermal_piml_ros.common.validation import check_beta

COMPONENTS = {'total': 'loads_W', 'solar': 'solar_W', 'albedo': 'albedo_W',
              'earth-ir': 'earth_ir_W'}


def add_arguments(p) -> None:
    add_spacecraft_argument(p)
    p.add_argument('--betas', default='0,30,60,90', metavar='DEG,DEG,...',
                   help='beta angles, one panel each (default: 0,30,60,90)')
    p.add_argument('--samples', type=int, default=360, metavar='M',
                   help='orbit positions per orbit (default: 360)')
    p.add_argument('--component', choices=sorted(COMPONENTS), default='total',
                   help='which load to plot (default: total absorbed power)')
    p.add_argument('--rays', type=int, default=None, metavar='N',
                   help='Monte Carlo rays per dense node (default: the package default)')
    p.add_argument('--seed', type=int, default=0, metavar='S', help='random seed (default: 0)')
    p.add_argument('--out', default='loads.png', metavar='FILE.png',
                   help='output PNG (default: loads.png)')


def parse_betas(text: str) -> list:
    try:
        betas = [float(b) for b in text.split(',') if b.strip()]
    except ValueError:
        raise ValueError(f'--betas must be a comma-separated list of numbers, got {text!r}') \
            from None
    if not betas:
        raise ValueError('--betas: give at least one beta angle')
    return [check_beta(b, '--betas') for b in betas]


def run(args) -> int:
    betas = parse_betas(args.betas)
    if args.samples < 2:
        raise ValueError(f'--samples must be >= 2, got {args.samples}')
    if args.rays is not None and args.rays < 1:
        raise ValueError(f'--rays must be >= 1, got {args.rays}')
    sc = spacecraft_from(args.spacecraft)
    import matplotlib

    from thermal_piml_ros.radiation.cache import orbit_loads
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    angles = np.arange(args.samples + 1) * 360.0 / args.samples      # closed: 0 .. 360
    ncols = 1 if len(betas) == 1 else 2
    nrows = math.ceil(len(betas) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(6.4 * ncols + 2.2, 3.8 * nrows),
                             sharex=True, sharey=True, squeeze=False)
    colours = plt.get_cmap('tab20')(np.linspace(0, 1, 20))
    slices = sc.dense_slices()
    for ax, beta in zip(axes.flat, betas):
        ol = orbit_loads(sc, beta, angles, n_rays=args.rays, seed=args.seed, progress=True)
        q = getattr(ol, COMPONENTS[args.component])
        q = np.broadcast_to(q, ol.loads_W.shape)
        for s, sl in enumerate(slices):
            ax.plot(angles, q[:, sl].sum(axis=1), color=colours[(2 * s) % 20 + (2 * s) // 20],
                    lw=1.4, label=sc.surfaces[s].name)
        ax.plot(angles, q.sum(axis=1), color='k', lw=1.8, ls='--', label='total')
        ax.fill_between(angles, 0, 1, where=ol.eclipse, transform=ax.get_xaxis_transform(),
                        color='0.88', zorder=0, label='eclipse')
        ax.set_title(f'beta = {beta:g} deg   (eclipse {100 * ol.eclipse[:-1].mean():.0f}% '
                     f'of the orbit, period {ol.period_s / 60:.1f} min)', fontsize=10)
        ax.set_xlim(0, 360)
        ax.set_xticks(np.arange(0, 361, 60))
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(betas):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel('orbit angle (deg, 0 = orbit noon)')
    for ax in axes[:, 0]:
        ax.set_ylabel(f'absorbed power, {args.component} (W)')
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='center right', fontsize=8, frameon=False)
    fig.suptitle(f'{sc.name}: absorbed {args.component} load per surface '
                 f'({sc.environment.altitude_km:g} km circular orbit, nadir pointing)')
    fig.tight_layout(rect=(0, 0, 1 - 2.0 / fig.get_figwidth(), 1))
    with atomic_path(args.out) as tmp:
        fig.savefig(tmp, format='png', dpi=110)
    plt.close(fig)
    print(f'wrote {args.out}')
    return 0

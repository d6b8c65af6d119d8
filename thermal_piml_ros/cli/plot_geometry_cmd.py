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
`thermal-piml plot-geometry`: 3D rendering of the surfaces and their dense nodes (PNG).

Rectangles are drawn as panels (with an arrow on each radiating side),
cylinders as tubes; dots are the dense node centres (SPEC section 4). The body
axes are drawn at the origin (+X velocity, +Y orbit normal, +Z nadir, drawn
downwards so that the Earth is below). With ``--beta`` and ``--orbit-angle``
the sun direction is drawn too.
"""
from __future__ import annotations

import math

import numpy as np

from thermal_piml_ros.cli.common import add_spacecraft_argument, spacecraft_from
from thermal_piml_ros.common.io_utils import atomic_path
from thermal_piml_ros.common.validation import check_beta


def add_arguments(p) -> None:
    add_spacecraft_argument(p)
    p.add_argument('--out', default='geometry.png', metavar='FILE.png',
                   help='output PNG (default: geometry.png)')
    p.add_argument('--no-nodes', action='store_true', help='do not draw the node centres')
    p.add_argument('--elev', type=float, default=22.0, help='view elevation, deg (default 22)')
    p.add_argument('--azim', type=float, default=-58.0, help='view azimuth, deg (default -58)')
    p.add_argument('--beta', type=float, default=None, metavar='DEG',
                   help='with --orbit-angle: draw the sun direction for this beta angle')
    p.add_argument('--orbit-angle', type=float, default=None, metavar='DEG',
                   help='orbit angle for the sun direction (0 = orbit noon)')


def run(args) -> int:
    for name in ('elev', 'azim', 'beta', 'orbit_angle'):
        value = getattr(args, name)
        if value is not None and not math.isfinite(value):
            raise ValueError(f'--{name.replace("_", "-")} must be finite')
    if (args.beta is None) != (args.orbit_angle is None):
        raise ValueError('--beta and --orbit-angle go together')
    if args.beta is not None:
        check_beta(args.beta, '--beta')
    sc = spacecraft_from(args.spacecraft)

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from thermal_piml_ros.geometry.mesh import cylinder_frame, dense_mesh

    mesh = dense_mesh(sc)
    fig = plt.figure(figsize=(9.5, 8))
    ax = fig.add_subplot(projection='3d')
    colours = plt.get_cmap('tab20')(np.linspace(0, 1, 20))
    lo, hi = mesh.positions.min(axis=0), mesh.positions.max(axis=0)
    for s in sc.surfaces:
        pts = np.array([s.origin, np.add(s.origin, s.u if s.is_2d else s.axis)])
        lo, hi = np.minimum(lo, pts.min(axis=0)), np.maximum(hi, pts.max(axis=0))
    size = float(max((hi - lo).max(), 1e-6))
    for k, s in enumerate(sc.surfaces):
        colour = colours[(2 * k) % 20 + (2 * k) // 20]
        o = np.asarray(s.origin, float)
        if s.is_2d:
            u, v = np.asarray(s.u, float), np.asarray(s.v, float)
            quad = [o, o + u, o + u + v, o + v]
            ax.add_collection3d(Poly3DCollection([quad], facecolor=colour, edgecolor='k',
                                                 linewidths=0.6, alpha=0.45))
            centre = o + 0.5 * (u + v)
            for sign in ((1, -1) if s.sides == 2 else (1,)):
                n = sign * s.normal * 0.12 * size
                ax.quiver(*centre, *n, color=colour, linewidth=1.5, arrow_length_ratio=0.3)
            label_at = centre
        else:
            a, e1, e2 = cylinder_frame(s)
            t = np.linspace(0, 1, 12)
            phi = np.linspace(0, 2 * math.pi, 33)
            tt, pp = np.meshgrid(t, phi, indexing='ij')
            xyz = (o[None, None, :] + tt[..., None] * np.asarray(s.axis)[None, None, :]
                   + s.radius * (np.cos(pp)[..., None] * e1 + np.sin(pp)[..., None] * e2))
            ax.plot_surface(xyz[..., 0], xyz[..., 1], xyz[..., 2], color=colour, alpha=0.55,
                            linewidth=0.2, edgecolor='k', shade=True)
            label_at = o + np.asarray(s.axis) + s.radius * e1
        ax.text(*label_at, f' {s.name}', fontsize=7, color='k')
        if not args.no_nodes:
            p = mesh.positions[mesh.surface_slice(k)]
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=3, color=colour, depthshade=False)
    axis_len = 0.3 * size
    for vec, name, colour in (((1, 0, 0), '+X velocity', 'tab:red'),
                              ((0, 1, 0), '+Y orbit normal', 'tab:green'),
                              ((0, 0, 1), '+Z nadir (Earth)', 'tab:blue')):
        v = np.asarray(vec, float) * axis_len
        ax.quiver(0, 0, 0, *v, color=colour, linewidth=2, arrow_length_ratio=0.15)
        ax.text(*(1.1 * v), name, color=colour, fontsize=8)
    title = f'{sc.name}: {len(sc.surfaces)} surfaces, {mesh.n_nodes} dense nodes'
    if args.beta is not None:
        from thermal_piml_ros.geometry.orbit import in_eclipse, sun_body
        sun = sun_body(args.beta, args.orbit_angle)[0] * 0.6 * size
        centre = 0.5 * (lo + hi)
        ax.quiver(*(centre + sun), *(-sun), color='orange', linewidth=3,   # from the sun
                  arrow_length_ratio=0.12)
        ax.text(*(centre + sun), 'sunlight', color='darkorange', fontsize=9)
        dark = bool(in_eclipse(sc.environment, args.beta, args.orbit_angle)[0])
        title += (f'\nsun at beta {args.beta:g} deg, orbit angle {args.orbit_angle:g} deg'
                  + (' (in eclipse)' if dark else ''))
    mid, half = 0.5 * (lo + hi), 0.5 * size * 1.1
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] + half, mid[2] - half)        # +Z (nadir) drawn downwards
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel('X (m)')
    ax.set_ylabel('Y (m)')
    ax.set_zlabel('Z (m, nadir down)')
    ax.view_init(elev=args.elev, azim=args.azim)
    ax.set_title(title, fontsize=10)
    with atomic_path(args.out) as tmp:
        fig.savefig(tmp, format='png', dpi=110)
    plt.close(fig)
    print(f'wrote {args.out}')
    return 0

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
`thermal-piml forecast CASE.json`: an orbit forecast with a schedule of extra dissipation.

The forecast runs along the orbit with
:func:`thermal_piml_ros.estimation.forecast.forecast`, the function the node's
``~/forecast_temperatures`` calls too.
"""
from __future__ import annotations

import numpy as np

from thermal_piml_ros.cli.common import (add_bounds_argument, case_spacecraft, emit_json,
                                         read_json, served_bounds)
from thermal_piml_ros.common.io_utils import atomic_path
from thermal_piml_ros.common.paths import shipped
from thermal_piml_ros.estimation.forecast import forecast, MAX_OUTPUTS, periodic_state
from thermal_piml_ros.estimation.limits import limits_from_params_file
from thermal_piml_ros.estimation.model_set import default_orbit_loads
from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
from thermal_piml_ros.models.names import MODEL_NAMES
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
from thermal_piml_ros.radiation.beta_grid import BetaGrid

CASE_KEYS = ('spacecraft', 'initial_temperatures_K', 'beta_deg', 'orbit_angle_deg',
             'horizon_s', 'output_interval_s', 'schedule')


def add_arguments(p) -> None:
    p.add_argument('case', help='case JSON: {"spacecraft", "initial_temperatures_K", "beta_deg", '
                                '"orbit_angle_deg", "horizon_s", "output_interval_s", '
                                '"schedule": [{"surface", "start_s", "end_s", "power_W"}]}')
    p.add_argument('--model', default='piml-a', choices=MODEL_NAMES,
                   help='model (default: piml-a)')
    p.add_argument('--checkpoint', default=None, help='checkpoint for piml-a/piml-as/ann '
                                                      '(default: the shipped one)')
    p.add_argument('--params', default=None, metavar='FILE',
                   help='node params file whose limits the crossings use '
                        '(default: the shipped config/thermal_estimator.yaml)')
    p.add_argument('--out', default=None, help='write the JSON here (default: stdout)')
    p.add_argument('--plot', default=None, metavar='PNG',
                   help='per-surface trajectories (min/max band, mean) with the limits')
    p.add_argument('--dense', action='store_true',
                   help=f'add temperatures_K[T][N] (the dense field at every output time; '
                        f'at most {MAX_OUTPUTS} times)')
    add_bounds_argument(p)


def _number(case: dict, key: str, default=None) -> float:
    if key not in case:
        if default is None:
            raise ValueError(f'case file: missing "{key}"')
        return default
    v = case[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f'case file: "{key}" must be a number')
    return float(v)


def load_case(path) -> dict:
    """
    Return the case as forecast arguments.

    The spacecraft path is taken relative to the working directory, then to the case
    file's folder. ``initial_temperatures_K`` None: default.
    """
    case = read_json(path, 'case file')
    unknown = sorted(set(case) - set(CASE_KEYS))
    if unknown:
        raise ValueError(f'case file: unknown key "{unknown[0]}" (keys: {", ".join(CASE_KEYS)})')
    sc_path = case_spacecraft(case, path)
    T0 = case.get('initial_temperatures_K')
    if T0 is not None and (not isinstance(T0, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in T0)):
        raise ValueError('case file: "initial_temperatures_K" must be a list of numbers')
    schedule = case.get('schedule', [])
    if not isinstance(schedule, list):
        raise ValueError('case file: "schedule" must be a list of {surface, start_s, end_s, '
                         'power_W}')
    return {'sc': load_spacecraft(sc_path),
            'initial_temperatures_k': None if T0 is None else np.asarray(T0, float),
            'beta_deg': _number(case, 'beta_deg'),
            'orbit_angle_deg': _number(case, 'orbit_angle_deg'),
            'horizon_s': _number(case, 'horizon_s'),
            'output_interval_s': _number(case, 'output_interval_s'),
            'schedule': schedule}


def run(args) -> int:
    case = load_case(args.case)
    sc = case.pop('sc')
    limits = limits_from_params_file(args.params or shipped('config', 'thermal_estimator.yaml'),
                                     sc.surface_names)
    physics = PhysicsSolver(sc)
    model = create_model(args.model, physics, checkpoint=args.checkpoint)
    served = served_bounds(sc, args.model, args.checkpoint, args.bounds)
    BetaGrid(sc).install()      # the node's loads (radiation.beta_grid): the same answers
    orbit_loads = default_orbit_loads(sc)
    if case['initial_temperatures_k'] is None:
        case['initial_temperatures_k'] = periodic_state(physics, case['beta_deg'],
                                                        case['orbit_angle_deg'], orbit_loads)
    kwargs = dict(case, orbit_loads=orbit_loads, limits=limits, want_dense=args.dense,
                  error_bounds=served)
    # The first call compiles (and validates the input); compute_time_s is then the
    # forecast itself, as a long-running process (the node) would see it.
    forecast(model, **kwargs)
    result = forecast(model, **kwargs)
    if args.plot:
        plot_forecast(result, limits, args.plot)
    emit_json(result.as_dict(dense=args.dense), args.out)
    return 0


def plot_forecast(result, limits, path) -> None:
    """
    Plot a PNG: one panel per surface, the min/max band and the mean against time.

    With the WARN (dashed) and ERROR (solid) limits.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    names = result.surface_names
    cols = 4
    rows = -(-len(names) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 2.6 * rows), sharex=True,
                             squeeze=False)
    t = np.asarray(result.times_s) / 60.0
    for j, ax in enumerate(axes.flat):
        if j >= len(names):
            ax.axis('off')
            continue
        ax.fill_between(t, result.surface_min_k[:, j], result.surface_max_k[:, j], alpha=0.3,
                        label='min..max')
        ax.plot(t, result.surface_mean_k[:, j], lw=1.2, label='mean')
        lim = limits.get(names[j])
        if lim is not None:
            for y in (lim.min_k, lim.max_k):
                ax.axhline(y, color='tab:red', lw=1.0)
            for y in (lim.min_k + lim.warn_margin_k, lim.max_k - lim.warn_margin_k):
                ax.axhline(y, color='tab:orange', lw=0.8, ls='--')
        ax.set_title(names[j], fontsize=9)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel('time, min')
    for ax in axes[:, 0]:
        ax.set_ylabel('K')
    fig.suptitle(f'forecast, model {result.model} (limits: ERROR red, WARN dashed)')
    fig.tight_layout()
    with atomic_path(path, '.png') as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)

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
`thermal-piml`: the package's one console script.

Each subcommand lives in its own module, which defines ``add_arguments(parser)``
and ``run(args) -> int``; this file only lists them (SPEC section 9). Any
``ValueError``, ``OSError`` or ``ArithmeticError`` (bad input: a file, an option, a
value, a number out of range) becomes a one-line ``thermal-piml <cmd>: error: ...``
on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from thermal_piml_ros.common.cpu_threads import limit_blas_threads
from thermal_piml_ros.common.errors import one_line

# subcommand -> (module, one-line help). Modules are imported only when needed.
COMMANDS = {
    'precompute': ('thermal_piml_ros.cli.precompute_cmd',
                   'view factors and orbit loads for a spacecraft file (cached)'),
    'predict': ('thermal_piml_ros.cli.predict_cmd', 'one prediction from a JSON case file'),
    'forecast': ('thermal_piml_ros.cli.forecast_cmd',
                 'a forecast along the orbit with a schedule: limit crossings, extremes, PNG'),
    'plot-loads': ('thermal_piml_ros.cli.plot_loads_cmd',
                   'PNG of absorbed loads per surface against orbit angle'),
    'plot-geometry': ('thermal_piml_ros.cli.plot_geometry_cmd',
                      'PNG rendering of the spacecraft geometry and its nodes'),
    'generate': ('thermal_piml_ros.cli.generate_cmd',
                 'HF orbit simulations written as rosbag2 bags'),
    'record': ('thermal_piml_ros.cli.record_cmd',
               'record ROS 2 topics into a rosbag2 bag (as ros2 bag record, mcap default)'),
    'reference': ('thermal_piml_ros.cli.reference_cmd',
                  'synthetic TD-format CSV exports from the independent reference solver'),
    'dataset': ('thermal_piml_ros.cli.dataset_cmd',
                'samples from bags and/or TD exports (even/odd split)'),
    'compare-sources': ('thermal_piml_ros.cli.compare_cmd',
                        'per-surface difference of the reference solver from the embedded one'),
    'train': ('thermal_piml_ros.cli.train_cmd', 'train piml-a, piml-as or ann'),
    'evaluate': ('thermal_piml_ros.cli.evaluate_cmd',
                 'all models on the held-out orbits: report + plots'),
    'bounds': ('thermal_piml_ros.cli.bounds_cmd',
               'fit the error bounds of every model (split conformal): error_bounds.json'),
    'bench': ('thermal_piml_ros.cli.bench_cmd', 'timing of every model (JSON)'),
    'calibrate': ('thermal_piml_ros.cli.calibrate_cmd',
                  "fit the spacecraft file's physical parameters to data (calibrated YAML)"),
}


def _load(name: str):
    return importlib.import_module(COMMANDS[name][0])


MAX_ERROR_CHARS = 300      # an argument error (e.g. a 10 kB --model value) is not echoed in full


class _Parser(argparse.ArgumentParser):
    """argparse with argument errors cut to one line of at most MAX_ERROR_CHARS."""

    def error(self, message):
        message = ' '.join(str(message).split())
        if len(message) > MAX_ERROR_CHARS:
            message = message[:MAX_ERROR_CHARS] + '...'
        super().error(message)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = _Parser(
        prog='thermal-piml',
        description='Physics-informed ML spacecraft thermal prediction (thermal_piml_ros).')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=_Parser)
    for name, (_, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if only is None or only == name:
            _load(name).add_arguments(p)
    return parser


def run_command(argv) -> int:
    """Run ``thermal-piml ARGV`` in this process (bad input raises, as in :func:`main`)."""
    args = build_parser(only=argv[0]).parse_args(list(argv))
    return int(_load(args.command).run(args) or 0)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    name = next((a for a in argv if not a.startswith('-')), None)
    parser = build_parser(only=name if name in COMMANDS else None)
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return 2
    limit_blas_threads()
    try:
        return int(_load(args.command).run(args) or 0)
    except KeyboardInterrupt:
        print(f'thermal-piml {args.command}: interrupted', file=sys.stderr)
        return 130
    except (ValueError, OSError, ArithmeticError) as exc:
        print(f'thermal-piml {args.command}: error: {one_line(exc)}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    raise SystemExit(main())

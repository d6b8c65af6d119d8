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

"""`thermal-piml predict CASE.json --model MODEL`: one prediction (SPEC section 10)."""
from __future__ import annotations


import numpy as np

from thermal_piml_ros.cli.common import (add_bounds_argument, case_spacecraft, emit_json,
                                         read_json, served_bounds)
from thermal_piml_ros.common.io_utils import check_output_file
from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft
from thermal_piml_ros.models.error_bounds import bound_fields
from thermal_piml_ros.models.names import MODEL_NAMES
from thermal_piml_ros.models.registry import create_model
from thermal_piml_ros.physics.embedded_model import PhysicsSolver
from thermal_piml_ros.physics.physical_bounds import (check_prediction_inputs,
                                                      check_prediction_output)


def add_arguments(p) -> None:
    p.add_argument('case', help='case JSON: {"spacecraft", "initial_temperatures_K", "loads_W", '
                                '"horizon_s"}')
    p.add_argument('--model', default='hf', choices=MODEL_NAMES, help='model (default: hf)')
    p.add_argument('--nodes', default=None,
                   help='nodalization for hf/lf: "n1,n2,..." (one per surface) or '
                        '"surface=n,..." (others keep the model default)')
    p.add_argument('--checkpoint', default=None, help='checkpoint for piml-a/piml-as/ann '
                                                      '(default: the shipped one)')
    p.add_argument('--out', default=None, help='write the JSON here (default: stdout)')
    add_bounds_argument(p)


def _number_list(case: dict, key: str) -> np.ndarray:
    if key not in case:
        raise ValueError(f'case file: missing "{key}"')
    value = case[key]
    if not isinstance(value, list) or not all(isinstance(v, (int, float)) and
                                              not isinstance(v, bool) for v in value):
        raise ValueError(f'case file: "{key}" must be a list of numbers')
    try:
        return np.asarray(value, float)
    except OverflowError:            # an integer beyond the float range
        raise ValueError(f'case file: "{key}" holds a number beyond the float range') from None


def load_case(path):
    """
    Read (spacecraft, T0, Q, horizon) from a case file.

    The spacecraft path is taken relative to the working directory, then to the case
    file's folder.
    """
    case = read_json(path, 'case file')
    sc_path = case_spacecraft(case, path)
    sc = load_spacecraft(sc_path)
    T0 = _number_list(case, 'initial_temperatures_K')
    Q = _number_list(case, 'loads_W')
    horizon = case.get('horizon_s', sc.solver.horizon)
    if isinstance(horizon, bool) or not isinstance(horizon, (int, float)) or \
            not -1e300 < horizon < 1e300:
        raise ValueError('case file: "horizon_s" must be a number (seconds)')
    return sc, T0, Q, float(horizon)


def run(args) -> int:
    if args.out:
        check_output_file(args.out)
    sc, T0, Q, horizon = load_case(args.case)
    T0, Q = check_prediction_inputs(T0, Q, sc, names=('initial temperatures', 'loads'))
    physics = PhysicsSolver(sc)
    model = create_model(args.model, physics, checkpoint=args.checkpoint, nodes=args.nodes)
    # The first call compiles (and validates the input); compute_time_s is then the
    # prediction itself, as a long-running process (the node) would see it.
    model.predict(T0, Q, horizon)
    pred = model.predict(T0, Q, horizon)
    check_prediction_output(pred.model, pred.temperatures_K, sc)
    floor = getattr(pred, 'floor_note', '')
    bounds, coverage, note = served_bounds(sc, args.model, args.checkpoint, args.bounds).lookup(
        pred.model, horizon, 'fallback' if floor else 'learned')
    out = dict(pred.as_dict(sc), physics_floor=bool(floor), message=floor or 'ok')
    emit_json(dict(out, **bound_fields(bounds, coverage, note)), args.out)
    return 0

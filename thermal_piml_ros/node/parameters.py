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
The thermal_estimator node's parameters: one table, declared once, validated in one place.

Every parameter is a row of :data:`PARAMETERS`. Rows whose name holds
``{material}`` or ``{surface}`` are templates, expanded once per material /
surface of the spacecraft file (their defaults come from that file, or from
``default_limits.*`` for the surface limits); rows with ``{sensor}`` are expanded
once per name of ``sensors.names`` (the sensor table,
:mod:`thermal_piml_ros.estimation.sensor_table`). The node declares the static
rows first, loads the spacecraft named by ``spacecraft_file``, then declares
the expanded rows (see :func:`declare_parameters`).

Validation (:func:`value_problem`, :func:`cross_problems`) is pure Python and
runs on the params file at start (the node exits naming the bad parameter) and
on every runtime change (``ros2 param set``: an invalid value is rejected and
the node keeps its old value). Rows marked ``read_only`` are fixed after start
(rclpy refuses changes to them).

The node is created with :data:`NODE_OPTIONS`: rclpy then declares every
override it was given (params files, ``-p``) with the given value, so
:func:`declare_parameters` sees them through the public API (``has_parameter``,
``get_parameter``, ``list_parameters``), checks each given value before the row
is declared with its descriptor, and finds the names the table does not know.
Those are logged in one warning and undeclared (a shared ``/**:`` file may carry
other nodes' parameters); they do not stop the node. rclpy cannot declare an
override whose value is an empty list (it has no type): then the node is created
without :data:`NODE_OPTIONS`, rclpy applies the overrides as each row is declared,
and unknown names go unreported (:data:`UNCHECKED_WARNING`).

This module imports ROS message types only inside :func:`descriptor` and
:func:`declare_parameters`, so the table and the checks are usable without ROS.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import hashlib
import math
import os
import pathlib
from typing import Any, Mapping

from thermal_piml_ros.common import paths
from thermal_piml_ros.common.constants import BODY_FRAME_ID, DEFAULT_TEMPERATURE_K
from thermal_piml_ros.estimation.limits import DEFAULT_LIMITS
from thermal_piml_ros.estimation.sensor_table import (check_sensor_names, parse_sensor_table,
                                                      SensorTable, SensorTableError)
from thermal_piml_ros.geometry.spacecraft import MATERIAL_KEYS, Spacecraft
from thermal_piml_ros.models.names import MODEL_NAMES, PHYSICS_MODELS
from thermal_piml_ros.physics.embedded_model import MAX_HORIZON_S
from thermal_piml_ros.physics.physical_bounds import physical_bounds


class ParameterError(ValueError):
    """An invalid parameter value; the message starts with the parameter's name."""


class OverridesNotDeclarable(RuntimeError):
    """rclpy could not declare the overrides automatically (an empty list has no type)."""


@dataclass(frozen=True)
class Param:
    """
    One parameter row.

    ``default`` is the value used when the params file does not set it; for
    template rows it is a callable ``(spacecraft, key, values) -> default``.
    ``lo``/``hi`` bound numbers (``lo_open``: the lower bound is excluded).
    """

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple = ()
    read_only: bool = False
    integer: bool = False
    range_from: Any = None      # (spacecraft) -> (lo, hi): a range the spacecraft decides
    check: Any = None           # (value) -> problem or None: a further check of the row
    array_of: type | None = None    # str / float: a string or double array (default a tuple)

    @property
    def spacecraft_ranged(self) -> bool:
        return self.range_from is not None

    @property
    def is_template(self) -> bool:
        return '{' in self.name


def _material_default(sc: Spacecraft, key: tuple, values: Mapping) -> float:
    material, prop = key
    return float(getattr(sc.materials[material], prop))


def _node_limit_default(sc: Spacecraft, key: tuple, values: Mapping):
    return getattr(sc.node_limits, key[0])


def _physical_range(sc: Spacecraft) -> tuple:
    """[sink temperature, max_k] of the spacecraft's physical bounds, K."""
    b = physical_bounds(sc)
    return b.min_measurement_k, math.floor(10.0 * b.max_k) / 10.0


def _surface_limit_default(sc: Spacecraft, key: tuple, values: Mapping) -> float:
    return float(values[f'default_limits.{key[1]}'])


def frame_id_problem(value: str) -> str | None:
    """Why ``value`` is not a usable TF frame id (None when it is)."""
    if not value:
        return 'must not be empty'
    if value.startswith('/'):
        return f"must not start with '/' (tf2 frame ids are relative), got {_shown(value)}"
    if any(c.isspace() or not c.isprintable() for c in value):
        return f'must not contain whitespace or control characters, got {_shown(value)}'
    return None


_MAT_RANGES = {'emissivity': (0.0, 1.0, False, 'IR emissivity (0..1)'),
               'absorptivity': (0.0, 1.0, False, 'solar absorptivity (0..1)'),
               'specific_heat': (0.0, 1.0e5, True, 'specific heat, J/kg/K (> 0)'),
               'conductivity': (0.0, 1.0e4, False, 'thermal conductivity, W/m/K (>= 0)'),
               'density': (0.0, 1.0e5, True, 'density, kg/m^3 (> 0)'),
               'thickness': (0.0, 10.0, True, 'shell / wall thickness, m (> 0)')}


PARAMETERS = (
    # --------------------------------------------------------------- files and models
    Param('spacecraft_file', 'config/spacecraft.yaml',
          'Spacecraft YAML file (SPEC section 3). A relative path is looked up in the working '
          'directory, then in the package share directory / repository root.', read_only=True),
    Param('default_model', 'piml-a', 'Model for service requests with model = "".',
          choices=MODEL_NAMES),
    Param('fallback_model', 'lf',
          'Physics model that answers for a learned model whose checkpoint is missing or '
          'corrupt (reported as WARN in /diagnostics).', choices=PHYSICS_MODELS, read_only=True),
    Param('estimator_model', 'hf',
          'Model that propagates the published estimate (hf recommended: coarser models '
          're-sample the dense field every step).', choices=MODEL_NAMES, read_only=True),
    Param('checkpoints.piml_a', 'models/piml_a.pt', 'Checkpoint of piml-a.', read_only=True),
    Param('checkpoints.piml_as', 'models/piml_as.pt', 'Checkpoint of piml-as.', read_only=True),
    Param('checkpoints.ann', 'models/ann_python.pt',
          'Checkpoint of ann (models/ann_td.pt: the ANN trained on the synthetic TD-format '
          'dataset).', read_only=True),
    # --------------------------------------------------------------- frames
    Param('frame_id', BODY_FRAME_ID,
          'TF frame of ~/thermal_state (header.frame_id): the spacecraft body, REP-105 '
          'base_link by default (the bags of thermal-piml generate use the same default).',
          check=frame_id_problem),
    # --------------------------------------------------------------- rates and horizon
    Param('publish_rate_hz', 10.0, 'Rate of ~/thermal_state and of the estimator update, Hz.',
          lo=0.1, hi=100.0),
    Param('diagnostics_rate_hz', 1.0, 'Rate of /diagnostics, Hz.', lo=0.1, hi=50.0),
    Param('default_horizon_s', 50.0, 'Horizon of service requests with horizon_s = 0, s.',
          lo=0.0, hi=MAX_HORIZON_S, lo_open=True),
    Param('input_timeout_s', 5.0,
          'Loads older than this give way to orbit-derived loads; no input for this long is '
          'reported as WARN (stale inputs), s.', lo=0.0, hi=86400.0, lo_open=True),
    Param('initial_temperature_k', DEFAULT_TEMPERATURE_K,
          'Uniform initial estimate, K, within the physical bounds of the spacecraft (sink '
          'temperature .. twice the hot-case equilibrium; 2.7 .. 764.1 K for the shipped one).',
          lo=0.0, hi=5000.0, lo_open=True, read_only=True, range_from=_physical_range),
    # --------------------------------------------------------------- estimator tuning
    Param('estimator.process_noise_k2_per_s', 0.05,
          'Growth of the estimate variance per second, K^2/s.', lo=0.0, hi=1.0e4),
    Param('estimator.initial_variance_k2', 25.0, 'Variance of the initial estimate, K^2.',
          lo=0.0, hi=1.0e6, lo_open=True, read_only=True),
    Param('estimator.measurement_variance_k2', 0.25,
          'Sensor variance used when a Temperature message has variance 0 (unknown), K^2.',
          lo=0.0, hi=1.0e6, lo_open=True),
    Param('estimator.correlation_length_m', 0.15,
          'Length of the Gaussian kernel that spreads a correction to nodes of the same '
          'surface, m (0: the measured node only).', lo=0.0, hi=100.0),
    Param('estimator.innovation_gate_sigma', 5.0,
          'Reject measurements whose innovation exceeds this many standard deviations '
          '(0: accept all).', lo=0.0, hi=1000.0),
    Param('estimator.reacquire_count', 5,
          'This many consecutive gated readings of one sensor that agree with each other '
          '(within 2 gate sqrt(R)) are believed (0: never).', lo=0, hi=1000, integer=True),
    Param('estimator.max_gap_s', 600.0,
          'Clock jumps longer than this re-anchor the estimate without integrating, s.',
          lo=0.0, hi=MAX_HORIZON_S, lo_open=True),
    Param('estimator.max_clock_skew_s', 0.5,
          'An input stamped up to this far after its receipt (clock skew) is applied at the '
          'receipt time; later stamps are refused (future_stamp), s.', lo=0.0, hi=60.0),
    Param('estimator.max_delay_s', 5.0,
          'An input stamped up to this long before the estimate is applied at its stamp '
          '(roll back and replay); older ones are refused (too_late), s (0: no replay).',
          lo=0.0, hi=60.0),
    # --------------------------------------------------------------- sensor table
    Param('sensors.names', (),
          'Sensor frames of the sensor table (a Temperature header.frame_id); each has '
          'sensors.<name>.surface and .index or .position_m. Frames not listed may be '
          '"<surface>/<dense index>".', read_only=True, array_of=str),
    Param('sensors.{sensor}.surface', '', 'Surface the sensor is on.', read_only=True),
    Param('sensors.{sensor}.index', -1,
          'Dense index of the sensor within its surface (-1: given by position_m).',
          lo=-1, hi=10 ** 6, integer=True, read_only=True),
    Param('sensors.{sensor}.position_m', (),
          'Position of the sensor on its surface, [x, y, z] m in the spacecraft frame (the '
          'dense cell of the surface holding it; within half a cell of the surface).',
          read_only=True, array_of=float),
    # --------------------------------------------------------------- serving
    Param('service.workers', 0,
          'Compute threads of the request pool (0: one per core).',
          lo=0, hi=64, integer=True, read_only=True),
    Param('service.max_pending', 64,
          'Requests that may wait in the pool; more are refused as busy.', lo=1, hi=10000,
          integer=True, read_only=True),
    Param('service.max_batch', 1,
          'Most piml requests of one padding bucket solved as one batch (1: no batching; '
          'batching measured slower on the 2-core machine, docs/ros_node.md).', lo=1,
          hi=64, integer=True, read_only=True),
    Param('service.batch_gather_s', 0.0,
          'How long a worker waits for more requests of a batch before solving, s.', lo=0.0,
          hi=0.1, read_only=True),
    Param('service.max_compute_s', 2.0,
          'Requests whose estimated compute time exceeds this are refused (the message says '
          'so and names the longest horizon allowed), s (0: no budget).', lo=0.0, hi=3600.0),
    Param('orbit_loads.beta_step_deg', 2.0,
          'Spacing of the beta grid of orbit loads (must divide 180), deg.', lo=0.0, hi=90.0,
          lo_open=True, read_only=True),
    Param('orbit_loads.cache_mb', 512.0,
          'Memory cap of the orbit-loads tables (least recently used go first; the 2-deg grid '
          'of the shipped spacecraft takes 437 MB), MB.', lo=16.0,
          hi=65536.0, read_only=True),
    # --------------------------------------------------------------- surface limits
    Param('default_limits.min_k', DEFAULT_LIMITS.min_k,
          'Default lower operating limit of a surface, K.',
          lo=0.0, hi=10000.0, read_only=True),
    Param('default_limits.max_k', DEFAULT_LIMITS.max_k,
          'Default upper operating limit of a surface, K.',
          lo=0.0, hi=10000.0, read_only=True),
    Param('default_limits.warn_margin_k', DEFAULT_LIMITS.warn_margin_k,
          'Default warning margin inside the limits, K.', lo=0.0, hi=1000.0, read_only=True),
    Param('limits.{surface}.min_k', _surface_limit_default,
          'Lower operating limit of the surface, K (ERROR below).', lo=0.0, hi=10000.0),
    Param('limits.{surface}.max_k', _surface_limit_default,
          'Upper operating limit of the surface, K (ERROR above).', lo=0.0, hi=10000.0),
    Param('limits.{surface}.warn_margin_k', _surface_limit_default,
          'WARN when the surface is within this margin of a limit, K.', lo=0.0, hi=1000.0),
    # --------------------------------------------------------------- spacecraft overrides
    Param('node_limits.min', _node_limit_default,
          'Fewest nodes per dimension a model may use on a surface.', lo=1, integer=True,
          read_only=True),
    Param('node_limits.max', _node_limit_default,
          'Most nodes per dimension a model may use on a surface (<= node_limits.dense of '
          'the spacecraft file).', lo=1, integer=True, read_only=True),
    Param('node_limits.kappa_lower', _node_limit_default,
          'Cost-loss lower node total (kappa_l).', lo=0.0, hi=1.0e6, read_only=True),
    Param('node_limits.kappa_upper', _node_limit_default,
          'Cost-loss upper node total (kappa_u).', lo=0.0, hi=1.0e6, read_only=True),
) + tuple(
    Param(f'materials.{{material}}.{prop}', _material_default, f'Material {desc}.',
          lo=lo, hi=hi, lo_open=lo_open, read_only=True)
    for prop, (lo, hi, lo_open, desc) in _MAT_RANGES.items())


# ============================================================================ expansion

def expanded_rows(sc: Spacecraft, values: Mapping) -> list:
    """Concrete rows (name, default) of the template rows for spacecraft ``sc``."""
    out = []
    for p in PARAMETERS:
        if p.spacecraft_ranged:
            lo, hi = p.range_from(sc)
            out.append(dataclasses.replace(p, lo=lo, hi=hi, lo_open=False))
            continue
        if not p.is_template and not p.name.startswith('node_limits.'):
            continue
        if p.name.startswith('node_limits.'):
            key = (p.name.split('.', 1)[1],)
            names = [(p.name, key)]
        elif '{material}' in p.name:
            prop = p.name.rsplit('.', 1)[1]
            names = [(p.name.format(material=m), (m, prop)) for m in sc.materials]
        elif '{sensor}' in p.name:
            prop = p.name.rsplit('.', 1)[1]
            names = [(p.name.format(sensor=n), (n, prop))
                     for n in values.get('sensors.names') or ()]
        else:
            prop = p.name.rsplit('.', 1)[1]
            names = [(p.name.format(surface=s), (s, prop)) for s in sc.surface_names]
        for name, key in names:
            default = p.default(sc, key, values) if callable(p.default) else p.default
            hi = p.hi
            if p.name == 'node_limits.min' or p.name == 'node_limits.max':
                hi = sc.node_limits.dense
            out.append(dataclasses.replace(p, name=name, default=default, hi=hi))
    return out


def phase1_rows() -> list:
    """Rows that do not depend on the spacecraft (declared first)."""
    return [p for p in PARAMETERS if not p.is_template and not p.spacecraft_ranged
            and not p.name.startswith('node_limits.')]


# ============================================================================ checks

def _shown(value: Any, limit: int = 60) -> str:
    """Show ``repr(value)`` cut to ``limit`` characters (a huge value is not echoed back)."""
    text = repr(value)
    return text if len(text) <= limit else f'{text[:limit]}... ({len(text)} characters)'


def value_problem(p: Param, value: Any) -> str | None:
    """Why ``value`` is invalid for row ``p`` (None when valid)."""
    if p.array_of is not None:
        return _array_problem(p, value)
    if isinstance(p.default, str):
        if not isinstance(value, str):
            return f'must be a string, got {_shown(value)}'
        if p.choices and value not in p.choices:
            return f'must be one of {", ".join(p.choices)}, got {_shown(value)}'
        return p.check(value) if p.check else None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f'must be a number, got {_shown(value)}'
    if p.integer and not isinstance(value, int):
        return f'must be an integer, got {_shown(value)}'
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        return f'must be finite, got {_shown(value)}'
    why = ' (the physical bounds of the spacecraft)' if p.spacecraft_ranged else ''
    if p.lo is not None and (x <= p.lo if p.lo_open else x < p.lo):
        return f'must be {">" if p.lo_open else ">="} {p.lo:g}{why}, got {x:g}'
    if p.hi is not None and x > p.hi:
        return f'must be <= {p.hi:g}{why}, got {x:g}'
    return p.check(value) if p.check else None


def _array_problem(p: Param, value: Any) -> str | None:
    """Why ``value`` is not a valid string / double array (None, unset, is valid)."""
    if value is None:
        return None
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        return f'must be a list, got {_shown(value)}'
    if p.array_of is str:
        if not all(isinstance(v, str) for v in value):
            return f'must be a list of strings, got {_shown(value)}'
        return None
    if not all(not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
               for v in value):
        return f'must be a list of finite numbers, got {_shown(value)}'
    return None


def initial_value(p: Param):
    """
    Return the value a row is declared with.

    Its default, or for an empty array its type (rclpy cannot tell the type of an empty
    list; the value is then unset, None).
    """
    if p.array_of is not None:
        if p.default:
            return list(p.default)
        from rclpy.parameter import Parameter
        return (Parameter.Type.STRING_ARRAY if p.array_of is str
                else Parameter.Type.DOUBLE_ARRAY)
    return float(p.default) if isinstance(p.default, float) else p.default


def sensor_table(values: Mapping, sc: Spacecraft) -> SensorTable:
    """Return the sensor table of the ``sensors.*`` parameters (ParameterError: bad one)."""
    try:
        return parse_sensor_table(sc, {k: v for k, v in values.items()
                                       if k.startswith('sensors.')})
    except SensorTableError as exc:
        raise ParameterError(str(exc)) from None


def cross_problems(values: Mapping, surface_names) -> list:
    """(name, problem) pairs of checks that span several parameters."""
    from thermal_piml_ros.estimation.limits import SurfaceLimits
    out = []
    if 'node_limits.min' in values and 'node_limits.max' in values:
        if values['node_limits.min'] > values['node_limits.max']:
            out.append(('node_limits.min', f'must be <= node_limits.max '
                                           f'({values["node_limits.max"]}), got '
                                           f'{values["node_limits.min"]}'))
    if 'node_limits.kappa_lower' in values and 'node_limits.kappa_upper' in values:
        if not values['node_limits.kappa_upper'] > values['node_limits.kappa_lower']:
            out.append(('node_limits.kappa_upper', 'must be > node_limits.kappa_lower'))
    groups = [('default_limits', 'default_limits')] + [(s, f'limits.{s}') for s in surface_names]
    for _, prefix in groups:
        keys = [f'{prefix}.{k}' for k in ('min_k', 'max_k', 'warn_margin_k')]
        if all(k in values for k in keys):
            lim = SurfaceLimits(*(float(values[k]) for k in keys))
            problem = lim.problem()
            if problem:
                out.append((prefix, problem))
    return out


def check_values(rows, values: Mapping, surface_names=()) -> None:
    """Raise :class:`ParameterError` for the first invalid value of ``rows`` in ``values``."""
    for p in rows:
        if p.name in values:
            problem = value_problem(p, values[p.name])
            if problem:
                raise ParameterError(f"parameter '{p.name}': {problem}")
    for name, problem in cross_problems(values, surface_names):
        raise ParameterError(f"parameter '{name}': {problem}")


# ============================================================================ spacecraft

def resolve_path(path: str) -> pathlib.Path:
    """
    Resolve ``path`` to an absolute path.

    As given when absolute; else the first that exists of the working directory and
    the shipped-file roots (source tree, installed share/); else the working-directory
    one.
    """
    p = pathlib.Path(os.path.expanduser(str(path)))
    if p.is_absolute():
        return p
    here = pathlib.Path.cwd() / p
    if here.exists():
        return here.resolve()
    shipped = paths.shipped(*p.parts)
    return shipped.resolve() if shipped.exists() else here


def apply_spacecraft_overrides(sc: Spacecraft, values: Mapping) -> Spacecraft:
    """
    Return the spacecraft with material properties and node limits taken from ``values``.

    When anything differs from the file, the content hash changes too, so on-disk
    caches keyed by it (view factors, orbit loads) are not reused for other materials.
    """
    mats = {}
    for m, mat in sc.materials.items():
        updates = {k: float(values.get(f'materials.{m}.{k}', getattr(mat, k)))
                   for k in MATERIAL_KEYS}
        new = dataclasses.replace(mat, **updates)
        if new != mat:
            mats[m] = new
    nl = sc.node_limits
    limits = dataclasses.replace(
        nl, min=int(values.get('node_limits.min', nl.min)),
        max=int(values.get('node_limits.max', nl.max)),
        kappa_lower=float(values.get('node_limits.kappa_lower', nl.kappa_lower)),
        kappa_upper=float(values.get('node_limits.kappa_upper', nl.kappa_upper)))
    if not mats and limits == nl:
        return sc
    out = sc.with_materials(**mats) if mats else sc
    out = dataclasses.replace(out, node_limits=limits)
    tag = repr((sorted((k, dataclasses.astuple(v)) for k, v in out.materials.items()),
                dataclasses.astuple(limits)))
    return dataclasses.replace(out, sha256=hashlib.sha256((sc.sha256 + tag).encode()).hexdigest())


# ============================================================================ rclpy glue

def descriptor(p: Param):
    """rcl_interfaces ParameterDescriptor of a row (with its range and read-only flag)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    text = p.description
    if p.choices:
        text += f' Choices: {", ".join(p.choices)}.'
    d = ParameterDescriptor(description=text, read_only=p.read_only)
    if p.choices:
        d.additional_constraints = 'one of: ' + ', '.join(p.choices)
    if p.integer and p.lo is not None:
        hi = int(p.hi) if p.hi is not None else 2 ** 31 - 1
        d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=hi, step=1)]
    elif not isinstance(p.default, str) and p.lo is not None and p.hi is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(p.lo),
                                                     to_value=float(p.hi), step=0.0)]
        if p.lo_open:
            d.additional_constraints = f'> {p.lo:g}'
    return d


#: Node keyword arguments :func:`declare_parameters` relies on: rclpy declares every
#: override it was given (``--params-file``, ``-p``), so the given names and values are
#: read with the public parameter API.
NODE_OPTIONS = {'automatically_declare_parameters_from_overrides': True}
#: Parameters rclpy declares on every node (not in the table, not unknown).
ROS_PARAMETERS = ('use_sim_time', 'start_type_description_service')
ROS_PARAMETER_PREFIXES = ('qos_overrides.',)
UNCHECKED_WARNING = ('parameter names are not checked: the overrides are not declared '
                     'automatically (rclpy cannot declare one that is an empty list), so '
                     'names thermal_estimator does not know are ignored unreported')
MAX_NAMES_SHOWN = 10


def _declare(node, rows, values: dict) -> None:
    """
    Declare ``rows`` on ``node`` (each once), collecting the effective values.

    A row given as an override is already declared by rclpy (:data:`NODE_OPTIONS`):
    its value is checked, then the row is declared again with its descriptor.
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    for p in rows:
        default = initial_value(p)
        value, given = default, node.has_parameter(p.name)
        if given:
            value = node.get_parameter(p.name).value
            problem = value_problem(p, value)
            if problem:
                raise ParameterError(f"parameter '{p.name}': {problem}")
            if isinstance(default, float):
                value = float(value)                    # accept 10 for 10.0
            node.undeclare_parameter(p.name)
        try:
            param = node.declare_parameter(p.name, value, descriptor(p), ignore_override=given)
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise ParameterError(f"parameter '{p.name}': {exc}") from None
        values[p.name] = param.value


def unknown_names(names, known) -> list:
    """Sorted ``names`` that are neither in ``known`` nor rclpy's own parameters."""
    return sorted(n for n in names if n not in known and n not in ROS_PARAMETERS
                  and not n.startswith(ROS_PARAMETER_PREFIXES))


def unknown_warning(unknown) -> str:
    """Word the one-line warning naming the ignored parameters (at most MAX_NAMES_SHOWN)."""
    shown = ', '.join(unknown[:MAX_NAMES_SHOWN])
    if len(unknown) > MAX_NAMES_SHOWN:
        shown += f' (and {len(unknown) - MAX_NAMES_SHOWN} more)'
    return (f'ignoring {len(unknown)} parameter(s) that thermal_estimator does not know '
            f"(a shared params file may hold other nodes' parameters; the table is in "
            f'docs/ros_node.md): {shown}')


def _drop_unknown(node, known) -> None:
    """Undeclare the overrides the table does not know, with one warning naming them."""
    from rcl_interfaces.srv import ListParameters
    names = node.list_parameters([], ListParameters.Request.DEPTH_RECURSIVE).names
    unknown = unknown_names(names, known)
    for name in unknown:
        node.undeclare_parameter(name)
    if unknown:
        node.get_logger().warning(unknown_warning(unknown))


def declare_parameters(node, load_spacecraft) -> tuple:
    """
    Declare every parameter of the table on ``node`` and validate them.

    ``node`` is created with :data:`NODE_OPTIONS`. ``load_spacecraft(path) ->
    Spacecraft`` loads the file named by ``spacecraft_file``. Returns (values dict,
    spacecraft with the overrides applied, rows). Raises :class:`ParameterError`
    naming the first bad parameter; overrides the table does not know are undeclared
    with one warning naming them.
    """
    values: dict = {}
    rows1 = phase1_rows()
    _declare(node, rows1, values)
    check_values(rows1, values)
    try:
        check_sensor_names(values)      # before they become parameter names
    except SensorTableError as exc:
        raise ParameterError(str(exc)) from None
    path = resolve_path(values['spacecraft_file'])
    try:
        sc_file = load_spacecraft(path)
    except ValueError as exc:
        raise ParameterError(f"parameter 'spacecraft_file': {exc}") from None
    rows2 = expanded_rows(sc_file, values)
    _declare(node, rows2, values)
    check_values(rows1 + rows2, values, sc_file.surface_names)
    _drop_unknown(node, values)
    sc = apply_spacecraft_overrides(sc_file, values)
    if sc is not sc_file:     # materials moved the physical bounds: check those ranges again
        check_values([p for p in expanded_rows(sc, values) if p.spacecraft_ranged], values)
    return values, sc, rows1 + rows2


def rows_by_name(rows) -> dict:
    return {p.name: p for p in rows}

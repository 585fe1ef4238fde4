# Copyright 2026 jerk_planner developers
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
Problem files: the YAML schema of ``jerk-planner plan`` (README, "Problem files").

Parsed with ``yaml.safe_load``; unknown keys, wrong types and bad values are errors that
name the key.
"""
from __future__ import annotations

from pathlib import Path

import yaml

from .problem import Boundary, check_waypoints, Limits, Mode, Problem, ProblemError, Weights

PROBLEM_KEYS = {'joint_names', 'waypoints', 'limits', 'execution_time', 'mode', 'weights',
                'boundary', 'min_interval', 'servo_period', 'max_execution_time'}
_BOUNDARY_KEYS = ('start_velocity', 'start_acceleration', 'end_velocity', 'end_acceleration')


def read_yaml(path) -> dict:
    """Load a YAML mapping with the safe loader; errors name the file and line."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as error:
        raise ProblemError(f'{path}: cannot read ({error.strerror})') from None
    except UnicodeDecodeError as error:
        raise ProblemError(f'{path}: not UTF-8 text (byte {error.start}: '
                           f'{error.reason})') from None
    try:
        data = yaml.safe_load(text)
    except RecursionError:
        raise ProblemError(f'{path}: YAML nested too deeply') from None
    except yaml.YAMLError as error:
        mark = getattr(error, 'problem_mark', None)
        where = f' line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        reason = getattr(error, 'problem', None) or 'malformed YAML'
        raise ProblemError(f'{path}:{where}: {reason}') from None
    if not isinstance(data, dict):
        raise ProblemError(f'{path}: expected a mapping of keys at the top level')
    return data


def check_keys(where: str, mapping, allowed, required=()):
    if not isinstance(mapping, dict):
        raise ProblemError(f'{where}: expected a mapping, got {type(mapping).__name__}')
    unknown = sorted(set(mapping) - set(allowed))
    if unknown:
        raise ProblemError(f'{where}: unknown key {unknown[0]!r} '
                           f'(allowed: {", ".join(sorted(allowed))})')
    missing = [key for key in required if key not in mapping]
    if missing:
        raise ProblemError(f'{where}: missing key {missing[0]!r}')


def _number(where, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProblemError(f'{where}: expected a number, got {value!r}')
    return float(value)


def limits_from_mapping(mapping, where='limits') -> Limits:
    check_keys(where, mapping, ('velocity', 'acceleration', 'jerk'),
               ('velocity', 'acceleration', 'jerk'))
    return Limits(mapping['velocity'], mapping['acceleration'], mapping['jerk'])


def problem_from_mapping(data: dict, waypoints=None, joint_count=None) -> Problem:
    """
    Build a :class:`Problem` from a parsed problem file.

    ``waypoints`` replaces the file's own (the Cartesian path supplies them from IK).
    """
    allowed = PROBLEM_KEYS if waypoints is None else PROBLEM_KEYS - {'waypoints'}
    required = ('waypoints', 'limits') if waypoints is None else ('limits',)
    check_keys('problem', data, allowed, required)
    limits = limits_from_mapping(data['limits'])
    if waypoints is None:
        waypoints = data['waypoints']
    joint_count = limits.joint_count
    boundary = None
    if 'boundary' in data:
        check_keys('boundary', data['boundary'], _BOUNDARY_KEYS)
        values = {key: data['boundary'].get(key, [0.0] * joint_count) for key in _BOUNDARY_KEYS}
        boundary = Boundary(**values)
    weights = Weights()
    if 'weights' in data:
        check_keys('weights', data['weights'], ('time', 'jerk'))
        weights = Weights(**{key: _number(f'weights.{key}', value)
                             for key, value in data['weights'].items()})
    execution_time = data.get('execution_time')
    if execution_time is not None:
        execution_time = _number('execution_time', execution_time)
    optional = {key: _number(key, data[key])
                for key in ('min_interval', 'servo_period', 'max_execution_time') if key in data}
    names = data.get('joint_names', ())
    if not isinstance(names, (list, tuple)) or not all(isinstance(n, str) for n in names):
        raise ProblemError('joint_names: expected a list of strings')
    mode = data.get('mode', 'fixed_time')
    if not isinstance(mode, str):
        raise ProblemError(f'mode: expected a string, got {mode!r}')
    problem = Problem(waypoints=waypoints, limits=limits, mode=Mode.parse(mode),
                      execution_time=execution_time, boundary=boundary, weights=weights,
                      joint_names=tuple(names), **optional)
    check_waypoints(problem.waypoints)
    return problem


def problem_to_mapping(problem: Problem) -> dict:
    """Return the problem-file mapping of a problem without anchoring (inverse of the above)."""
    boundary = problem.boundary
    data = {'joint_names': list(problem.joint_names),
            'mode': problem.mode.value,
            'waypoints': problem.waypoints.tolist(),
            'limits': {kind: getattr(problem.limits, kind).tolist()
                       for kind in ('velocity', 'acceleration', 'jerk')},
            'boundary': {key: getattr(boundary, key).tolist() for key in _BOUNDARY_KEYS},
            'min_interval': problem.min_interval,
            'servo_period': problem.servo_period,
            'max_execution_time': problem.max_execution_time}
    if problem.execution_time is not None:
        data['execution_time'] = problem.execution_time
    if problem.mode is Mode.TIME_JERK:
        data['weights'] = {'time': problem.weights.time, 'jerk': problem.weights.jerk}
    return data


def load_problem(path) -> Problem:
    """Read a problem file (README, "Problem files")."""
    return problem_from_mapping(read_yaml(path))

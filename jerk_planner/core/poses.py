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
The Cartesian planning path: platform poses -> inverse kinematics -> actuator knots.

Also the platform and pose files, and the paper's experiment trajectory (Eq. 21):
roll(t) = 10 deg * sin(pi t) about the home pose.
"""

import numpy as np
from scipy.spatial.transform import Rotation

from .problem import Problem, ProblemError
from .problem_file import check_keys, problem_from_mapping, PROBLEM_KEYS, read_yaml
from .stewart import check_reachable, KinematicsError, LEG_COUNT, StewartGeometry

#: A quaternion whose norm is within this of 1 is normalised; beyond it, rejected.
QUATERNION_NORM_TOLERANCE = 1e-3
LEG_NAMES = tuple(f'leg_{i + 1}' for i in range(LEG_COUNT))

_SYMMETRIC_KEYS = ('base_radius', 'platform_radius', 'base_pair_separation',
                   'platform_pair_separation', 'home_height')
_EXPLICIT_KEYS = ('base_anchors', 'platform_anchors', 'home_position')
PLATFORM_KEYS = _SYMMETRIC_KEYS + _EXPLICIT_KEYS + ('stroke_min', 'stroke_max', 'max_condition')
#: What every ``platform.*`` parameter is, with its unit (either the symmetric form or the
#: explicit anchors, and the stroke range).
PLATFORM_DESCRIPTIONS = {
    'base_radius': 'symmetric form: radius of the base anchors, m',
    'platform_radius': 'symmetric form: radius of the platform anchors, m',
    'base_pair_separation': 'symmetric form: angle between the two base anchors of a pair, '
                            'rad',
    'platform_pair_separation': 'symmetric form: angle between the two platform anchors of '
                                'a pair, rad',
    'home_height': 'symmetric form: height of the platform frame above the base at home, m',
    'base_anchors': 'explicit form: the 6 base anchors in the base frame, x y z each, m '
                    '(18 numbers)',
    'platform_anchors': 'explicit form: the 6 platform anchors in the platform frame, x y z '
                        'each, m (18 numbers)',
    'home_position': 'explicit form: position of the platform frame at home, x y z, m',
    'stroke_min': 'shortest leg stroke from home, m (negative: shorter than at home)',
    'stroke_max': 'longest leg stroke from home, m',
    'max_condition': 'largest accepted condition number of the inverse Jacobian of a pose',
}


def normalise_quaternions(quaternions, tolerance=QUATERNION_NORM_TOLERANCE) -> np.ndarray:
    """
    Return unit quaternions (x, y, z, w), shape (k, 4).

    Raises
    ------
    KinematicsError
        For a quaternion that is not finite or whose norm is further than ``tolerance``
        from 1, naming its index.

    """
    quaternions = np.atleast_2d(np.asarray(quaternions, dtype=float))
    norms = np.linalg.norm(quaternions, axis=1)
    bad = np.flatnonzero(~(np.abs(norms - 1) <= tolerance))
    if bad.size:
        i = int(bad[0])
        raise KinematicsError(
            f'pose {i}: quaternion {quaternions[i].tolist()} has norm {norms[i]:.6g}; expected '
            f'a unit quaternion (within {tolerance:g})')
    return quaternions / norms[:, None]


def flatten_parameters(mapping, prefix='') -> dict:
    """Nested mappings to ROS-style dotted names: {'a': {'b': 1}} -> {'a.b': 1}."""
    flat = {}
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten_parameters(value, name + '.'))
        else:
            flat[name] = value
    return flat


def ros_parameters(data: dict) -> dict:
    """
    Return the flat parameters of a ROS 2 parameter file, or of a plain mapping.

    A parameter file is ``{node_name: {ros__parameters: {...}}}``; the first node with
    ``ros__parameters`` is used.
    """
    for value in data.values():
        if isinstance(value, dict) and 'ros__parameters' in value:
            return flatten_parameters(value['ros__parameters'])
    return flatten_parameters(data)


def _platform_number(parameters, key):
    value = parameters[f'platform.{key}']
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProblemError(f'platform.{key}: expected a number, got {value!r}')
    return float(value)


def platform_from_parameters(parameters: dict) -> StewartGeometry:
    """
    Build the geometry from flat ``platform.*`` parameters (SI: m, rad).

    Either the symmetric form (``base_radius``, ``platform_radius``,
    ``base_pair_separation``, ``platform_pair_separation``, ``home_height``) or explicit
    anchors (``base_anchors`` and ``platform_anchors`` as 18 numbers each, row by row,
    and ``home_position``), plus ``stroke_min``, ``stroke_max`` and optionally
    ``max_condition``.
    """
    given = {key.split('.', 1)[1] for key in parameters if key.startswith('platform.')}
    unknown = sorted(given - set(PLATFORM_KEYS))
    if unknown:
        raise ProblemError(f'platform.{unknown[0]}: unknown key '
                           f'(allowed: {", ".join(PLATFORM_KEYS)})')
    for key in ('stroke_min', 'stroke_max'):
        if key not in given:
            raise ProblemError(f'platform.{key}: missing')
    common = {key: _platform_number(parameters, key) for key in ('stroke_min', 'stroke_max')}
    if 'max_condition' in given:
        common['max_condition'] = _platform_number(parameters, 'max_condition')
    if given & set(_EXPLICIT_KEYS):
        missing = [key for key in _EXPLICIT_KEYS if key not in given]
        if missing:
            raise ProblemError(f'platform.{missing[0]}: missing (explicit anchors need '
                               f'{", ".join(_EXPLICIT_KEYS)})')
        return StewartGeometry(*(parameters[f'platform.{key}'] for key in _EXPLICIT_KEYS),
                               **common)
    missing = [key for key in _SYMMETRIC_KEYS if key not in given]
    if missing:
        raise ProblemError(f'platform.{missing[0]}: missing')
    return StewartGeometry.symmetric(
        *(_platform_number(parameters, key) for key in _SYMMETRIC_KEYS), **common)


def load_platform(path) -> StewartGeometry:
    """Read the platform geometry from a parameter file (``config/stewart_platform.yaml``)."""
    return platform_from_parameters(ros_parameters(read_yaml(path)))


def _pose(index, entry):
    where = f'poses[{index}]'
    check_keys(where, entry, ('position', 'quaternion', 'rpy_deg'), ('position',))
    if ('quaternion' in entry) == ('rpy_deg' in entry):
        raise ProblemError(f'{where}: give exactly one of quaternion or rpy_deg')
    try:
        position = np.array(entry['position'], dtype=float)
        if 'quaternion' in entry:
            orientation = np.array(entry['quaternion'], dtype=float)
            expected = 4
        else:
            orientation = np.array(entry['rpy_deg'], dtype=float)
            expected = 3
    except (TypeError, ValueError):
        raise ProblemError(f'{where}: expected numbers') from None
    if position.shape != (3,) or orientation.shape != (expected,):
        raise ProblemError(f'{where}: position needs 3 numbers and '
                           f'{"quaternion 4" if expected == 4 else "rpy_deg 3"}')
    if not (np.all(np.isfinite(position)) and np.all(np.isfinite(orientation))):
        raise ProblemError(f'{where}: non-finite value')
    if expected == 3:
        orientation = Rotation.from_euler('xyz', orientation, degrees=True).as_quat()
    return position, orientation


def poses_from_mapping(data: dict):
    """Return (positions (k, 3) m, quaternions (k, 4)) of a pose file's ``poses`` list."""
    entries = data.get('poses')
    if not isinstance(entries, list) or not entries:
        raise ProblemError('poses: expected a non-empty list of poses')
    pairs = [_pose(i, entry) for i, entry in enumerate(entries)]
    positions = np.array([p for p, _ in pairs])
    try:
        quaternions = normalise_quaternions([q for _, q in pairs])
    except KinematicsError as error:
        raise ProblemError(f'poses: {error}') from None
    return positions, quaternions


def pose_problem(geometry: StewartGeometry, positions, quaternions, data: dict) -> Problem:
    """
    Build the joint-space problem of a Cartesian path: the poses' strokes as via points.

    ``data`` holds the problem-file keys other than ``waypoints`` (limits per actuator in
    m/s, m/s^2, m/s^3, mode, execution_time, ...).

    Raises
    ------
    KinematicsError
        If a pose is unreachable or near-singular (naming the waypoint and the leg).

    """
    stroke = check_reachable(geometry, positions, normalise_quaternions(quaternions))
    settings = dict(data)
    settings.setdefault('joint_names', list(LEG_NAMES))
    return problem_from_mapping(settings, waypoints=stroke)


def load_pose_problem(path, geometry: StewartGeometry) -> Problem:
    """Read a pose file (README, "Pose files") and build its joint-space problem."""
    data = read_yaml(path)
    check_keys('problem', data, (PROBLEM_KEYS - {'waypoints'}) | {'poses'}, ('poses', 'limits'))
    positions, quaternions = poses_from_mapping(data)
    settings = {key: value for key, value in data.items() if key != 'poses'}
    return pose_problem(geometry, positions, quaternions, settings)


def roll_trajectory(geometry: StewartGeometry, amplitude=np.radians(10.0), frequency=0.5,
                    duration=4.0, instruction_cycle=0.02):
    """
    Sample the paper's experiment (Eq. 21): roll = amplitude * sin(2 pi f t) about home.

    With the defaults, 10 deg * sin(pi t) for two periods at the paper's 20 ms instruction
    cycle: 201 poses.

    Returns
    -------
    times : ndarray, shape (k,)
        Instruction times, s.
    positions : ndarray, shape (k, 3)
        The home position at every instant, m.
    quaternions : ndarray, shape (k, 4)
        Roll about the base x axis (x, y, z, w).

    """
    count = int(round(duration / instruction_cycle))
    times = np.arange(count + 1) * instruction_cycle
    roll = amplitude * np.sin(2 * np.pi * frequency * times)
    quaternions = Rotation.from_euler('x', roll[:, None]).as_quat()
    positions = np.tile(geometry.home_position, (times.size, 1))
    return times, positions, quaternions

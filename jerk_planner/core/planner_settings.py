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
The planner node's settings, validated from flat ROS-style parameters (SI units).

One validator for start-up and for every parameter change, so a rejected change names the
parameter and the reason and leaves the old settings in force.
"""

from dataclasses import dataclass
import math

from .poses import platform_from_parameters
from .problem import Limits, Mode, ProblemError, Weights
from .stewart import LEG_COUNT, StewartGeometry
from .streaming import StreamSettings

ON_INFEASIBLE = ('reject', 'extend_time')
TIMINGS = ('free', 'anchored')

#: Every planner parameter with its default; ``platform.*`` come from the parameter file.
DEFAULTS = {
    'joint_names': ['leg_1', 'leg_2', 'leg_3', 'leg_4', 'leg_5', 'leg_6'],
    'frame_id': 'base_link',
    'state_topic': '/mock_servo/joint_states',
    'servo_trajectory_topic': '/mock_servo/active_trajectory',
    'servo_period': 0.001,
    'mode': 'fixed_time',
    'execution_time': 4.0,
    'weights.time': 0.5,
    'weights.jerk': 0.5,
    'limits.velocity': [0.385] * LEG_COUNT,
    'limits.acceleration': [3.0] * LEG_COUNT,
    'limits.jerk': [40.0] * LEG_COUNT,
    'min_interval': 0.001,
    'on_infeasible': 'reject',
    'part_size': 0,
    'max_waypoints': 2000,
    'replan_lead_time': 0.1,
    'instruction_cycle': 0.0,
    'timing': 'free',
    'retiming_tolerance': 0.0,
    'retiming_weight': 0.0,
    'retiming_free_ends': 0.0,
    'stream.horizon': 8,
    'stream.lead_time': 0.05,
    'solver_time_budget': 0.0,
}

DESCRIPTIONS = {
    'joint_names': 'actuator (joint) names, in the order of the legs',
    'frame_id': 'frame of incoming poses and of published trajectories',
    'state_topic': 'sensor_msgs/JointState of the servo; the first plan after a (re)start '
                   "starts from it ('' to start from the first waypoint)",
    'servo_trajectory_topic': 'trajectory_msgs/JointTrajectory the servo executes (latched); '
                              'a planner restarted mid-motion takes over from its command '
                              "at the takeover ('' to ignore it)",
    'servo_period': 'period of the published trajectory points, s',
    'mode': 'fixed_time, min_time or time_jerk',
    'execution_time': 'total time T for fixed_time, s (a JointTrajectory request may carry '
                      "its own as the last point's time_from_start)",
    'weights.time': 'k_T of the time_jerk objective',
    'weights.jerk': 'k_J of the time_jerk objective',
    'limits.velocity': 'per-actuator velocity limit, m/s',
    'limits.acceleration': 'per-actuator acceleration limit, m/s^2',
    'limits.jerk': 'per-actuator jerk limit, m/s^3',
    'min_interval': 'lower bound on every knot interval, s',
    'on_infeasible': 'reject: publish nothing; extend_time: plan at the minimum feasible T',
    'part_size': 'plan paths with more gaps than this in parts of this many (0: whole)',
    'max_waypoints': 'largest accepted number of waypoints in one request',
    'replan_lead_time': 'how far ahead of now a new plan takes over, s',
    'instruction_cycle': 'nominal time between poses of a PoseArray, s (0: share '
                         'execution_time out by travel, paper Eq. 20)',
    'timing': 'free: optimise the knot times under T; anchored: keep every via point within '
              'retiming_tolerance of its nominal time',
    'retiming_tolerance': 'anchored: largest shift of a via point from its nominal time, s '
                          '(0: exactly on time)',
    'retiming_weight': 'anchored: penalty on the squared shifts, added to the jerk integral',
    'retiming_free_ends': 'anchored: via points this close to the start or end keep free '
                          'times (room to accelerate into a moving reference), s',
    'stream.horizon': '~/pose_stream: cycles by which the command lags the stream (>= 2)',
    'stream.lead_time': '~/pose_stream: time from a pose to the takeover of its plan, s '
                        '(at most stream.horizon - 1 instruction cycles)',
    'solver_time_budget': 'wall time one request may spend solving, s (0: no limit); past '
                          'it the best iterate is verified and published only if feasible',
}

READ_ONLY = ('joint_names', 'servo_period', 'state_topic', 'servo_trajectory_topic')


def _positive(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and value > 0):
        raise ProblemError(f'{name}: must be a positive number, got {value!r}')
    return float(value)


def _non_negative(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and value >= 0):
        raise ProblemError(f'{name}: must be a number >= 0, got {value!r}')
    return float(value)


@dataclass(frozen=True)
class PlannerSettings:
    """Validated settings of the planner node (see :data:`DESCRIPTIONS`)."""

    joint_names: tuple
    frame_id: str
    servo_period: float
    mode: Mode
    execution_time: float
    weights: Weights
    limits: Limits
    min_interval: float
    on_infeasible: str
    part_size: int
    max_waypoints: int
    replan_lead_time: float
    instruction_cycle: float
    platform: StewartGeometry | None
    timing: str = 'free'
    retiming_tolerance: float = 0.0
    retiming_weight: float = 0.0
    retiming_free_ends: float = 0.0
    stream: StreamSettings | None = None
    solver_time_budget: float = 0.0

    @classmethod
    def from_parameters(cls, parameters: dict) -> 'PlannerSettings':
        """Validate flat parameters; raise ProblemError naming the first bad one."""
        values = dict(DEFAULTS)
        values.update(parameters)
        names = tuple(values['joint_names'])
        if not names or not all(isinstance(n, str) and n for n in names):
            raise ProblemError('joint_names: expected a non-empty list of names')
        if len(set(names)) != len(names):
            raise ProblemError(f'joint_names: duplicate names in {list(names)}')
        count = len(names)
        limits = {}
        for kind in ('velocity', 'acceleration', 'jerk'):
            array = list(values[f'limits.{kind}'])
            if len(array) != count:
                raise ProblemError(f'limits.{kind}: expected {count} values (one per joint), '
                                   f'got {len(array)}')
            limits[kind] = [_positive(f'limits.{kind}[{i}]', v) for i, v in enumerate(array)]
        if values['timing'] not in TIMINGS:
            raise ProblemError(f'timing: expected one of {", ".join(TIMINGS)}, '
                               f'got {values["timing"]!r}')
        if values['on_infeasible'] not in ON_INFEASIBLE:
            raise ProblemError(f'on_infeasible: expected one of {", ".join(ON_INFEASIBLE)}, '
                               f'got {values["on_infeasible"]!r}')
        for name in ('part_size', 'max_waypoints'):
            if isinstance(values[name], bool) or not isinstance(values[name], int) or (
                    values[name] < (0 if name == 'part_size' else 2)):
                raise ProblemError(f'{name}: expected an integer >= '
                                   f'{0 if name == "part_size" else 2}, got {values[name]!r}')
        servo_period = _positive('servo_period', values['servo_period'])
        min_interval = _positive('min_interval', values['min_interval'])
        execution_time = _positive('execution_time', values['execution_time'])
        if execution_time < 3 * min_interval:
            raise ProblemError(f'execution_time: {execution_time:g} s is shorter than the '
                               f'three intervals of min_interval {min_interval:g} s that '
                               f'the smallest plan needs')
        platform = None
        if any(key.startswith('platform.') for key in parameters):
            platform = platform_from_parameters(
                {k: v for k, v in parameters.items() if k.startswith('platform.')})
            if count != LEG_COUNT:
                raise ProblemError(f'joint_names: a Stewart platform has {LEG_COUNT} legs, '
                                   f'got {count} names')
        if isinstance(values['stream.horizon'], bool) or not isinstance(
                values['stream.horizon'], int) or values['stream.horizon'] < 2:
            raise ProblemError(f'stream.horizon: expected an integer >= 2, got '
                               f'{values["stream.horizon"]!r}')
        cycle = _non_negative('instruction_cycle', values['instruction_cycle'])
        lead = _positive('stream.lead_time', values['stream.lead_time'])
        stream = None
        if cycle:
            try:
                stream = StreamSettings(cycle, values['stream.horizon'], lead,
                                        _non_negative('retiming_tolerance',
                                                      values['retiming_tolerance']))
            except ValueError as error:
                raise ProblemError(f'stream.{error}') from None
        weights = Weights(_positive('weights.time', values['weights.time']),
                          _positive('weights.jerk', values['weights.jerk']))
        return cls(names, str(values['frame_id']), servo_period, Mode.parse(values['mode']),
                   execution_time, weights, Limits(**limits), min_interval,
                   values['on_infeasible'], values['part_size'], values['max_waypoints'],
                   _positive('replan_lead_time', values['replan_lead_time']),
                   _non_negative('instruction_cycle', values['instruction_cycle']), platform,
                   values['timing'],
                   _non_negative('retiming_tolerance', values['retiming_tolerance']),
                   _non_negative('retiming_weight', values['retiming_weight']),
                   _non_negative('retiming_free_ends', values['retiming_free_ends']),
                   stream, _non_negative('solver_time_budget', values['solver_time_budget']))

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
    'transport_margin': 0.01,
    'instruction_cycle': 0.0,
    'timing': 'free',
    'retiming_tolerance': 0.0,
    'retiming_weight': 0.0,
    'retiming_free_ends': 0.0,
    'stream.horizon': 3,
    'stream.lead_time': 0.04,
    'solver_time_budget': 0.0,
    'max_execution_time': 60.0,
}

#: The range of every number (inclusive, SI; for a list, of each entry), checked on start-up
#: and on every change and shown by ``ros2 param describe``. The limits span what real
#: actuators have, linear (m) or rotary (rad), so that a typo of a few orders of magnitude
#: is refused instead of planned.
RANGES = {
    'servo_period': (1e-4, 0.1),
    'execution_time': (1e-3, 3600.0),
    'max_execution_time': (0.01, 3600.0),
    'weights.time': (1e-9, 1e9),
    'weights.jerk': (1e-9, 1e9),
    'limits.velocity': (1e-4, 100.0),
    'limits.acceleration': (1e-3, 1e4),
    'limits.jerk': (1e-2, 1e6),
    'min_interval': (1e-5, 10.0),
    'part_size': (0, 1000),
    'max_waypoints': (2, 100_000),
    'replan_lead_time': (1e-3, 10.0),
    'transport_margin': (0.0, 10.0),
    'instruction_cycle': (0.0, 10.0),
    'retiming_tolerance': (0.0, 10.0),
    'retiming_weight': (0.0, 1e9),
    'retiming_free_ends': (0.0, 10.0),
    'stream.horizon': (2, 1000),
    'stream.lead_time': (1e-3, 10.0),
    'solver_time_budget': (0.0, 3600.0),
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
    'transport_margin': 'a plan taking over a running one must be ready this long before its '
                        'takeover, or it is planned again with a longer lead, s (time to '
                        'publish it and for the servo to receive it)',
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
    'max_execution_time': 'longest T a request may ask for or be planned at, s; bounds a '
                          'plan to max_execution_time / servo_period + 1 points',
}

READ_ONLY = ('joint_names', 'servo_period', 'state_topic', 'servo_trajectory_topic')


def _number(name, value, index=None):
    """Check a number against :data:`RANGES`; an integer where the range is of integers."""
    low, high = RANGES[name]
    label = name if index is None else f'{name}[{index}]'
    integral = isinstance(low, int)
    kinds = (int,) if integral else (int, float)
    if isinstance(value, bool) or not isinstance(value, kinds) or not (
            math.isfinite(value) and low <= value <= high):
        kind = 'an integer' if integral else 'a number'
        raise ProblemError(f'{label}: must be {kind} from {low:g} to {high:g}, got {value!r}')
    return value if integral else float(value)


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
    max_execution_time: float = 60.0
    transport_margin: float = 0.01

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
        frame_id = values['frame_id']
        if not isinstance(frame_id, str) or not frame_id.strip():
            raise ProblemError(f'frame_id: must name a frame (poses and plans are in it), got '
                               f'{frame_id!r}')
        limits = {}
        for kind in ('velocity', 'acceleration', 'jerk'):
            array = list(values[f'limits.{kind}'])
            if len(array) != count:
                raise ProblemError(f'limits.{kind}: expected {count} values (one per joint), '
                                   f'got {len(array)}')
            limits[kind] = [_number(f'limits.{kind}', v, i) for i, v in enumerate(array)]
        if values['timing'] not in TIMINGS:
            raise ProblemError(f'timing: expected one of {", ".join(TIMINGS)}, '
                               f'got {values["timing"]!r}')
        if values['on_infeasible'] not in ON_INFEASIBLE:
            raise ProblemError(f'on_infeasible: expected one of {", ".join(ON_INFEASIBLE)}, '
                               f'got {values["on_infeasible"]!r}')
        numbers = {name: _number(name, values[name]) for name in RANGES
                   if not name.startswith('limits.')}
        if numbers['execution_time'] < 3 * numbers['min_interval']:
            raise ProblemError(f'execution_time: {numbers["execution_time"]:g} s is shorter '
                               f'than the three intervals of min_interval '
                               f'{numbers["min_interval"]:g} s that the smallest plan needs')
        if numbers['execution_time'] > numbers['max_execution_time']:
            raise ProblemError(f'execution_time: {numbers["execution_time"]:g} s is beyond '
                               f'max_execution_time {numbers["max_execution_time"]:g} s')
        if numbers['transport_margin'] >= numbers['replan_lead_time']:
            raise ProblemError(f'transport_margin: {numbers["transport_margin"]:g} s is not '
                               f'below replan_lead_time {numbers["replan_lead_time"]:g} s: '
                               f'every replan would be planned again')
        platform = None
        if any(key.startswith('platform.') for key in parameters):
            platform = platform_from_parameters(
                {k: v for k, v in parameters.items() if k.startswith('platform.')})
            if count != LEG_COUNT:
                raise ProblemError(f'joint_names: a Stewart platform has {LEG_COUNT} legs, '
                                   f'got {count} names')
        stream = None
        cycle, horizon = numbers['instruction_cycle'], numbers['stream.horizon']
        if cycle:
            room = (horizon - 1) * cycle
            if numbers['stream.lead_time'] > room + 1e-12:
                raise ProblemError(f'stream.lead_time: {numbers["stream.lead_time"]:g} s is '
                                   f'more than stream.horizon - 1 = {horizon - 1} instruction '
                                   f'cycles ({room:g} s): the newest pose would be due before '
                                   f'its plan takes over')
            stream = StreamSettings(cycle, horizon, numbers['stream.lead_time'],
                                    numbers['retiming_tolerance'])
        return cls(names, frame_id, numbers['servo_period'], Mode.parse(values['mode']),
                   numbers['execution_time'],
                   Weights(numbers['weights.time'], numbers['weights.jerk']),
                   Limits(**limits), numbers['min_interval'], values['on_infeasible'],
                   numbers['part_size'], numbers['max_waypoints'], numbers['replan_lead_time'],
                   numbers['instruction_cycle'], platform, values['timing'],
                   numbers['retiming_tolerance'], numbers['retiming_weight'],
                   numbers['retiming_free_ends'], stream, numbers['solver_time_budget'],
                   numbers['max_execution_time'], numbers['transport_margin'])

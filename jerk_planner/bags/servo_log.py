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
What a servo run puts in its bag, shared by the mock_servo node and in-process runs.

Topics: ``/mock_servo/commanded``, ``/mock_servo/actual`` and ``/mock_servo/tracking_error``
(``sensor_msgs/JointState`` each, one per servo step, effort = feed-forward force, applied
force and their difference, N), the planner's ``/jerk_planner/joint_trajectory`` and its
``/diagnostics`` (which carry the limits of the run).
"""

import numpy as np

from .bag import BagWriter, RELIABLE_LATCHED, TYPESTORE

TRAJECTORY_TOPIC = '/jerk_planner/joint_trajectory'
STATE_TOPICS = ('/mock_servo/commanded', '/mock_servo/actual', '/mock_servo/tracking_error')
RAW_TOPICS = (('/jerk_planner/waypoints', 'geometry_msgs/msg/PoseArray'),
              ('/jerk_planner/joint_waypoints', 'trajectory_msgs/msg/JointTrajectory'),
              ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'))
_types = TYPESTORE.types
NANOSECONDS = 1_000_000_000


def open_servo_bag(directory, flush_period=0.25) -> BagWriter:
    """Open a bag with every topic of a servo run registered."""
    bag = BagWriter(directory, flush_period)
    bag.add_topic(TRAJECTORY_TOPIC, 'trajectory_msgs/msg/JointTrajectory', RELIABLE_LATCHED)
    for topic, typename in RAW_TOPICS:
        bag.add_topic(topic, typename)
    for topic in STATE_TOPICS:
        bag.add_topic(topic, 'sensor_msgs/msg/JointState')
    return bag


def _stamp(time_ns):
    return _types['builtin_interfaces/msg/Time'](int(time_ns // NANOSECONDS),
                                                 int(time_ns % NANOSECONDS))


def write_step(bag: BagWriter, time_ns, names, command, feedforward, step):
    """Write the commanded state, the actual state and their difference at one step."""
    header = _types['std_msgs/msg/Header'](_stamp(time_ns), '')
    joint_state = _types['sensor_msgs/msg/JointState']
    position = np.asarray(command[0], dtype=float)
    velocity = np.asarray(command[1], dtype=float)
    messages = (joint_state(header, names, position, velocity, feedforward),
                joint_state(header, names, step.actual_position, step.actual_velocity,
                            step.applied_force),
                joint_state(header, names, position - step.actual_position,
                            velocity - step.actual_velocity, feedforward - step.applied_force))
    for topic, message in zip(STATE_TOPICS, messages):
        bag.write(topic, message, time_ns)


def write_limits(bag: BagWriter, time_ns, limits, message='in-process run'):
    """Write a planner diagnostics record with the limits, as the planner node does."""
    key_value = _types['diagnostic_msgs/msg/KeyValue']
    values = [key_value(f'limits.{kind}', ','.join(f'{v:.9g}' for v in row))
              for kind, row in zip(('velocity', 'acceleration', 'jerk'), limits.as_rows())]
    status = _types['diagnostic_msgs/msg/DiagnosticStatus'](0, 'jerk_planner: plan', message,
                                                            '', values)
    array = _types['diagnostic_msgs/msg/DiagnosticArray'](
        _types['std_msgs/msg/Header'](_stamp(time_ns), ''), [status])
    bag.write('/diagnostics', array, time_ns)


def write_trajectory(bag: BagWriter, time_ns, names, frame_id, samples):
    """Write a planned trajectory as the planner node publishes it (a point per sample)."""
    duration = _types['builtin_interfaces/msg/Duration']
    point = _types['trajectory_msgs/msg/JointTrajectoryPoint']
    offsets = np.round(samples.times * NANOSECONDS).astype(np.int64)
    points = [point(p, v, a, np.zeros(0), duration(int(t // NANOSECONDS), int(t % NANOSECONDS)))
              for p, v, a, t in zip(samples.positions, samples.velocities, samples.accelerations,
                                    offsets.tolist())]
    message = _types['trajectory_msgs/msg/JointTrajectory'](
        _types['std_msgs/msg/Header'](_stamp(time_ns), frame_id), list(names), points)
    bag.write(TRAJECTORY_TOPIC, message, time_ns)

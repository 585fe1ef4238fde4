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

"""Small rclpy message helpers: durations, diagnostics, serialized trajectories."""

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory

from ..codec.cdr import decode_joint_trajectory
from ..codec.trajectory_messages import in_joint_order, NANOSECONDS, sampled_trajectory


def duration_message(nanoseconds: int) -> Duration:
    return Duration(sec=int(nanoseconds // NANOSECONDS), nanosec=int(nanoseconds % NANOSECONDS))


def diagnostic_status(name, level, message, values: dict) -> DiagnosticStatus:
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id='',
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def sampled_trajectory_from_cdr(data: bytes, period_ns: int, joint_names=None):
    """
    Return serialized JointTrajectory bytes as a :class:`SampledTrajectory` (or None).

    As :func:`sampled_trajectory`, decoded straight into arrays (:mod:`.cdr`) when the
    message has the common layout, through rclpy message objects otherwise.
    """
    decoded = decode_joint_trajectory(data)
    if decoded is None:
        return sampled_trajectory(deserialize_message(data, JointTrajectory), period_ns,
                                  joint_names)
    return in_joint_order(decoded.stamp_ns, decoded.names, (
        decoded.positions, decoded.velocities, decoded.accelerations), period_ns, joint_names)

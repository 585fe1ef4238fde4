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

"""Small rclpy message helpers: times in nanoseconds, diagnostics, sampled trajectories."""

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import numpy as np
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory

from .cdr import decode_joint_trajectory
from .core.execution import SampledTrajectory

NANOSECONDS = 1_000_000_000


def time_nanoseconds(stamp) -> int:
    return int(stamp.sec) * NANOSECONDS + int(stamp.nanosec)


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
    return _in_joint_order(decoded.stamp_ns, decoded.names, (
        decoded.positions, decoded.velocities, decoded.accelerations), period_ns, joint_names)


def sampled_trajectory(message, period_ns: int, joint_names=None):
    """
    Return a servo-period JointTrajectory as a :class:`SampledTrajectory`.

    With ``joint_names``, its columns in that order. None without points, without
    velocities and accelerations on every point, or when one of ``joint_names`` is missing.
    """
    names = tuple(message.joint_names)
    points = message.points
    if not points or any(len(p.velocities) != len(names) or len(p.accelerations)
                         != len(names) for p in points):
        return None
    fields = [np.array([getattr(p, field) for p in points], dtype=float)
              for field in ('positions', 'velocities', 'accelerations')]
    return _in_joint_order(time_nanoseconds(message.header.stamp), names, fields, period_ns,
                           joint_names)


def _in_joint_order(stamp_ns, names, fields, period_ns, joint_names):
    """Return the (k, N) ``fields`` with columns in ``joint_names`` order, or None if absent."""
    if joint_names is None:
        joint_names = names
    elif any(name not in names for name in joint_names):
        return None
    order = [names.index(name) for name in joint_names]
    return SampledTrajectory(stamp_ns, tuple(joint_names),
                             *(np.ascontiguousarray(values[:, order]) for values in fields),
                             period_ns)

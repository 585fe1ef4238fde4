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
A JointTrajectory's fields as arrays, without rclpy.

The functions read message fields only, so they take rclpy messages (the nodes) and
mcap_ros2's decoded ones (bag analysis) alike.
"""

import numpy as np

from ..core.execution import SampledTrajectory

NANOSECONDS = 1_000_000_000


def time_nanoseconds(stamp) -> int:
    """Return a builtin_interfaces Time or Duration in ns."""
    return int(stamp.sec) * NANOSECONDS + int(stamp.nanosec)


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
    return in_joint_order(time_nanoseconds(message.header.stamp), names, fields, period_ns,
                          joint_names)


def in_joint_order(stamp_ns, names, fields, period_ns, joint_names):
    """Return the (k, N) ``fields`` with columns in ``joint_names`` order, or None if absent."""
    if joint_names is None:
        joint_names = names
    elif any(name not in names for name in joint_names):
        return None
    order = [names.index(name) for name in joint_names]
    return SampledTrajectory(stamp_ns, tuple(joint_names),
                             *(np.ascontiguousarray(values[:, order]) for values in fields),
                             period_ns)

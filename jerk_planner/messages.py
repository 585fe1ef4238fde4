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

"""Conversions between ROS 2 messages and the core's numpy arrays (SI units)."""

from array import array

from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import numpy as np
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint


NANOSECONDS = 1_000_000_000


def time_message(nanoseconds: int) -> Time:
    return Time(sec=int(nanoseconds // NANOSECONDS), nanosec=int(nanoseconds % NANOSECONDS))


def time_nanoseconds(stamp) -> int:
    return int(stamp.sec) * NANOSECONDS + int(stamp.nanosec)


def duration_message(nanoseconds: int) -> Duration:
    return Duration(sec=int(nanoseconds // NANOSECONDS), nanosec=int(nanoseconds % NANOSECONDS))


def _doubles(row) -> array:
    return array('d', np.ascontiguousarray(row, dtype=float).tobytes())


def trajectory_message(names, frame_id, stamp_ns, offsets_ns, positions, velocities,
                       accelerations) -> JointTrajectory:
    """Build a JointTrajectory with one point per row; offsets are time_from_start, ns."""
    message = JointTrajectory()
    message.header.stamp = time_message(stamp_ns)
    message.header.frame_id = frame_id
    message.joint_names = list(names)
    message.points = [
        JointTrajectoryPoint(positions=_doubles(p), velocities=_doubles(v),
                             accelerations=_doubles(a), time_from_start=duration_message(t))
        for p, v, a, t in zip(positions, velocities, accelerations, offsets_ns.tolist())]
    return message


def diagnostic_status(name, level, message, values: dict) -> DiagnosticStatus:
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id='',
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])

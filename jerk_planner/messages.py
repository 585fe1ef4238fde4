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

from .core.poses import normalise_quaternions
from .core.problem import ProblemError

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


def poses_from_message(message):
    """Positions (k, 3) and unit quaternions (k, 4) of a PoseArray; ProblemError if bad."""
    count = len(message.poses)
    data = np.array([[p.position.x, p.position.y, p.position.z, p.orientation.x,
                      p.orientation.y, p.orientation.z, p.orientation.w]
                     for p in message.poses], dtype=float).reshape(count, 7)
    bad = np.argwhere(~np.isfinite(data))
    if bad.size:
        raise ProblemError(f'poses[{bad[0][0]}]: non-finite value')
    try:
        quaternions = normalise_quaternions(data[:, 3:]) if count else data[:, 3:]
    except ValueError as error:
        raise ProblemError(f'poses: {error}') from None
    return data[:, :3], quaternions


def joint_waypoints_from_message(message, joint_names):
    """
    Positions (m, N) in the order of ``joint_names``, and T if the request carries one.

    Raises ProblemError for unknown, missing or duplicate joint names and for points whose
    positions do not have one value per joint.
    """
    names = list(message.joint_names)
    if len(set(names)) != len(names):
        raise ProblemError(f'joint_names: duplicate names in {names}')
    unknown = sorted(set(names) - set(joint_names))
    if unknown:
        raise ProblemError(f'joint_names: unknown joint {unknown[0]!r} '
                           f'(expected {list(joint_names)})')
    missing = [n for n in joint_names if n not in names]
    if missing:
        raise ProblemError(f'joint_names: missing joint {missing[0]!r}')
    order = [names.index(n) for n in joint_names]
    rows = []
    for index, point in enumerate(message.points):
        if len(point.positions) != len(names):
            raise ProblemError(f'points[{index}].positions: expected {len(names)} values, '
                               f'got {len(point.positions)}')
        rows.append(np.asarray(point.positions, dtype=float)[order])
    duration = (time_nanoseconds(message.points[-1].time_from_start) / NANOSECONDS
                if message.points else 0.0)
    return np.array(rows).reshape(len(rows), len(joint_names)), (duration or None)


def diagnostic_status(name, level, message, values: dict) -> DiagnosticStatus:
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id='',
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])

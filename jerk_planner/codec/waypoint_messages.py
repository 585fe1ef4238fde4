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
Waypoint requests from messages, without rclpy.

The functions read message fields only, so they take rclpy messages (the planner node)
and mcap_ros2's decoded ones (bag replay) alike.
"""

import numpy as np

from ..core.poses import normalise_quaternions
from ..core.problem import ProblemError

NANOSECONDS = 1_000_000_000


def duration_seconds(duration) -> float:
    return (int(duration.sec) * NANOSECONDS + int(duration.nanosec)) / NANOSECONDS


def stamp_seconds(stamp) -> float:
    return (int(stamp.sec) * NANOSECONDS + int(stamp.nanosec)) / NANOSECONDS


def poses_from_message(message):
    """Positions (k, 3) and unit quaternions (k, 4) of a PoseArray; ProblemError if bad."""
    return pose_arrays(message.poses)


def path_from_message(message):
    """
    Positions, unit quaternions and nominal times of a nav_msgs/Path.

    Pose i is due ``poses[i].header.stamp - header.stamp`` seconds after the plan takes
    over, the same convention as a JointTrajectory's time_from_start.
    """
    positions, quaternions = pose_arrays([p.pose for p in message.poses])
    start = stamp_seconds(message.header.stamp)
    times = np.array([stamp_seconds(p.header.stamp) - start for p in message.poses])
    if times.size and (np.any(times < 0) or np.any(np.diff(times) <= 0)):
        index = int(np.flatnonzero(np.concatenate([times[:1] < 0, np.diff(times) <= 0]))[0])
        raise ProblemError(f'poses[{index}].header.stamp: stamps must increase from '
                           f'header.stamp, pose {index} is due at {times[index]:g} s')
    return positions, quaternions, times


def pose_arrays(poses):
    """Positions (k, 3) and unit quaternions (k, 4) of geometry_msgs/Pose objects."""
    count = len(poses)
    data = np.array([[p.position.x, p.position.y, p.position.z, p.orientation.x,
                      p.orientation.y, p.orientation.z, p.orientation.w]
                     for p in poses], dtype=float).reshape(count, 7)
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
    Positions (m, N) in the order of ``joint_names``, T, and the nominal times.

    T is the last point's time_from_start (None when 0). When the points' times increase
    from the first to the last, they are also the nominal times, shape (m,); when only the
    last point has a time (the others 0), the nominal times are None.

    Raises ProblemError for unknown, missing or duplicate joint names, for points whose
    positions do not have one value per joint, and for times that are negative or follow
    neither rule, naming the point.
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
    times = np.array([duration_seconds(p.time_from_start) for p in message.points])
    waypoints = np.array(rows).reshape(len(rows), len(joint_names))
    if np.any(times < 0):
        index = int(np.flatnonzero(times < 0)[0])
        raise ProblemError(f'points[{index}].time_from_start: {times[index]:g} s is negative')
    duration = float(times[-1]) if times.size else 0.0
    if times.size < 2 or not np.any(times[:-1]):
        return waypoints, (duration or None), None
    later = np.diff(times) > 0
    if not np.all(later):
        index = int(np.flatnonzero(~later)[0]) + 1
        raise ProblemError(f'points[{index}].time_from_start: {times[index]:g} s is not after '
                           f'point {index - 1} ({times[index - 1]:g} s); give increasing times '
                           'on every point, or a time on the last point only (T)')
    return waypoints, duration, times

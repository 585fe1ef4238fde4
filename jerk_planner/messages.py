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

"""Small rclpy message helpers: times in nanoseconds, diagnostics, a trajectory's command."""

from dataclasses import dataclass

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import numpy as np

NANOSECONDS = 1_000_000_000


def time_nanoseconds(stamp) -> int:
    return int(stamp.sec) * NANOSECONDS + int(stamp.nanosec)


def duration_message(nanoseconds: int) -> Duration:
    return Duration(sec=int(nanoseconds // NANOSECONDS), nanosec=int(nanoseconds % NANOSECONDS))


def diagnostic_status(name, level, message, values: dict) -> DiagnosticStatus:
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id='',
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


@dataclass(frozen=True)
class TrajectoryArrays:
    """A JointTrajectory as arrays: start (ns), offsets (ns, shape (k,)), and (k, N) states."""

    stamp_ns: int
    names: tuple
    offsets_ns: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    @classmethod
    def of_message(cls, message) -> 'TrajectoryArrays | None':
        """Decode once; None without points or without velocities and accelerations."""
        names = tuple(message.joint_names)
        points = message.points
        if not points or any(len(p.velocities) != len(names) or len(p.accelerations)
                             != len(names) for p in points):
            return None
        return cls(time_nanoseconds(message.header.stamp), names,
                   np.array([p.time_from_start.sec * NANOSECONDS + p.time_from_start.nanosec
                             for p in points]),
                   np.array([p.positions for p in points], dtype=float),
                   np.array([p.velocities for p in points], dtype=float),
                   np.array([p.accelerations for p in points], dtype=float))

    def command_at(self, joint_names, earliest_ns: int):
        """
        Return the command at the first point not before ``earliest_ns``, in joint_names order.

        Returns (stamp_ns, positions, velocities, accelerations), or None when the
        trajectory has ended by then or lacks one of the joints.
        """
        if any(name not in self.names for name in joint_names):
            return None
        order = [self.names.index(name) for name in joint_names]
        index = int(np.searchsorted(self.offsets_ns, earliest_ns - self.stamp_ns))
        if index >= self.offsets_ns.size:
            return None
        return (self.stamp_ns + int(self.offsets_ns[index]), self.positions[index, order],
                self.velocities[index, order], self.accelerations[index, order])

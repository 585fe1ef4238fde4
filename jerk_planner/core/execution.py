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
Which command a servo applies at each step, given the trajectories it has received.

A trajectory takes over at its start stamp; until then the running one goes on (or the
servo holds its last command). A trajectory whose start has already passed is executed from
the offset reached. A trajectory whose command at its takeover would jump more than
``max_command_jump`` from the current command is refused, and the current one goes on.
Times are integer nanoseconds, so the servo grid never drifts.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SampledTrajectory:
    """A trajectory sampled every ``period_ns`` from ``stamp_ns``: arrays of shape (k, N)."""

    stamp_ns: int
    names: tuple
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    period_ns: int

    @property
    def end_ns(self) -> int:
        return self.stamp_ns + (self.positions.shape[0] - 1) * self.period_ns

    def first_step_from(self, time_ns):
        """
        Return the first sample at or after ``time_ns``.

        As (stamp_ns, position, velocity, acceleration); None when the trajectory has ended
        by then.
        """
        index = max(-(-(time_ns - self.stamp_ns) // self.period_ns), 0)
        if index >= self.positions.shape[0]:
            return None
        return (self.stamp_ns + index * self.period_ns, self.positions[index],
                self.velocities[index], self.accelerations[index])

    def command(self, time_ns):
        """Return (position, velocity, acceleration) at ``time_ns``; at rest after the end."""
        index = int(round((time_ns - self.stamp_ns) / self.period_ns))
        if index >= self.positions.shape[0]:
            last = self.positions[-1]
            return last, np.zeros_like(last), np.zeros_like(last)
        return self.positions[index], self.velocities[index], self.accelerations[index]


class TrajectoryExecutor:
    """The servo's choice of command, step by step (see the module notes)."""

    def __init__(self, settle_ns: int, max_command_jump: float):
        self.settle_ns = settle_ns
        self.max_command_jump = max_command_jump
        self.current = None
        self.queued = []
        self.hold = None
        self.refusals = []

    def offer(self, trajectory: SampledTrajectory):
        """Queue a trajectory; it replaces any queued one that would start after it."""
        self.queued = sorted([t for t in self.queued if t.stamp_ns < trajectory.stamp_ns]
                             + [trajectory], key=lambda t: t.stamp_ns)
        if self.current is None:
            self.current = self.queued.pop(0)
            self.hold = self.current.positions[0]

    def command_at(self, time_ns):
        """Return the command for the step at ``time_ns`` and whether to log that step."""
        while self.queued and self.queued[0].stamp_ns <= time_ns:
            self._take_over(self.queued.pop(0), time_ns)
        current = self.current
        if current is None or time_ns < current.stamp_ns:
            rest = np.zeros_like(self.hold)
            command, logging = (self.hold, rest, rest), False
        else:
            command = current.command(time_ns)
            logging = time_ns <= current.end_ns + self.settle_ns
        self.hold = command[0]
        return command, logging

    def executing(self, time_ns) -> bool:
        """Whether a step at ``time_ns`` still belongs to a trajectory or its settling."""
        return self.current is not None and time_ns <= self.current.end_ns + self.settle_ns

    def _take_over(self, candidate, time_ns):
        jump = float(np.max(np.abs(candidate.command(time_ns)[0] - self.hold)))
        if jump > self.max_command_jump:
            self.refusals.append(jump)
            return
        self.current = candidate

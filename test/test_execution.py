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

"""The servo's choice of command: takeover at the stamp, holding, refusing a jump."""

from jerk_planner.core.execution import SampledTrajectory, TrajectoryExecutor
import numpy as np

MS = 1_000_000


def _ramp(stamp_ms, start, slope, count=11):
    positions = (start + slope * np.arange(count))[:, None] * np.ones((1, 2))
    velocity = np.full_like(positions, slope * 1000)
    return SampledTrajectory(stamp_ms * MS, ('a', 'b'), positions, velocity,
                             np.zeros_like(positions), MS)


def test_the_running_trajectory_goes_on_until_the_next_ones_stamp():
    executor = TrajectoryExecutor(settle_ns=2 * MS, max_command_jump=1e-3)
    executor.offer(_ramp(0, 0.0, 1e-4))
    executor.offer(_ramp(5, 5e-4, 0.0))
    commands = [executor.command_at(t * MS)[0][0][0] for t in range(8)]
    np.testing.assert_allclose(commands, [0, 1e-4, 2e-4, 3e-4, 4e-4, 5e-4, 5e-4, 5e-4])


def test_hold_before_the_start_rest_after_the_end_and_logging_window():
    executor = TrajectoryExecutor(settle_ns=2 * MS, max_command_jump=1e-3)
    executor.offer(_ramp(3, 0.0, 1e-4, count=3))
    (position, velocity, _), logging = executor.command_at(1 * MS)
    assert position[0] == 0.0 and velocity[0] == 0.0 and not logging
    (position, velocity, _), logging = executor.command_at(7 * MS)
    assert position[0] == 2e-4 and velocity[0] == 0.0 and logging
    assert executor.executing(7 * MS) and not executor.executing(8 * MS)


def test_a_trajectory_that_would_jump_is_refused():
    executor = TrajectoryExecutor(settle_ns=0, max_command_jump=1e-3)
    executor.offer(_ramp(0, 0.0, 0.0))
    executor.offer(_ramp(2, 5e-3, 0.0))
    assert executor.command_at(3 * MS)[0][0][0] == 0.0
    assert executor.refusals == [5e-3]


def test_a_later_request_replaces_a_queued_one_that_starts_after_it():
    executor = TrajectoryExecutor(settle_ns=0, max_command_jump=1.0)
    executor.offer(_ramp(0, 0.0, 0.0))
    executor.offer(_ramp(8, 0.2, 0.0))
    executor.offer(_ramp(4, 0.1, 0.0))
    assert [t.stamp_ns for t in executor.queued] == [4 * MS]

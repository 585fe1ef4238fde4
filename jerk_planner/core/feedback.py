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
A real platform's run: the planner's commands and the drives' feedback, matched in time.

The command in force at an instant is the newest plan started by then, each from its
header stamp until the next one's, as the servo executes them (:mod:`.execution`); after
the last plan's end its last point holds. Between its servo-period samples the command is
the cubic Hermite curve through their positions and velocities (the spline's own degree).
The feedback (a drive's ``sensor_msgs/JointState``) comes at its own rate, with jitter and
gaps: the command is evaluated at each feedback stamp, nothing is interpolated across a
gap, and the gaps longer than :data:`GAP_PERIODS` feedback periods are listed.
"""

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicHermiteSpline

#: A feedback gap longer than this many of its periods is reported.
GAP_PERIODS = 3


@dataclass(frozen=True)
class FeedbackRun:
    """
    Feedback samples with the command at their stamps, and the command on its own grid.

    Times are in s from the first plan's start; arrays are (k, N) in ``joint_names`` order.
    ``command_times`` and ``command_velocities`` are the executed command at the servo
    period, for its peaks and jerk; ``gaps`` are (start s, length s) of the feedback gaps.
    """

    joint_names: tuple
    times: np.ndarray
    commanded_positions: np.ndarray
    commanded_velocities: np.ndarray
    actual_positions: np.ndarray
    command_times: np.ndarray
    command_velocities: np.ndarray
    feedback_period: float
    samples_total: int
    gaps: tuple


def executed_command(plans):
    """
    Join plans as the servo executes them: each from its stamp until the next one's.

    ``plans`` are :class:`~jerk_planner.core.execution.SampledTrajectory` of one joint order,
    sorted by stamp. Returns the grid (ns) and the positions and velocities on it.
    """
    times, positions, velocities = [], [], []
    for plan, following in zip(plans, list(plans[1:]) + [None]):
        offsets = plan.stamp_ns + np.arange(plan.positions.shape[0], dtype=np.int64) * (
            plan.period_ns)
        keep = offsets < following.stamp_ns if following is not None else slice(None)
        times.append(offsets[keep])
        positions.append(plan.positions[keep])
        velocities.append(plan.velocities[keep])
    return np.concatenate(times), np.vstack(positions), np.vstack(velocities)


def feedback_gaps(stamps_ns, period_ns):
    """(start, length) in ns of every interval between samples longer than GAP_PERIODS."""
    steps = np.diff(stamps_ns)
    long = np.flatnonzero(steps > GAP_PERIODS * period_ns)
    return [(int(stamps_ns[i]), int(steps[i])) for i in long]


def match_feedback(plans, joint_names, stamps_ns, feedback_names, feedback_positions):
    """
    Evaluate the command at every feedback stamp from the first plan's start on.

    ``feedback_names`` name the columns of ``feedback_positions`` (k, M): a drive may report
    more joints, in another order; every one of ``joint_names`` must be among them.
    Feedback before the first plan's start has no command and is left out.

    Raises
    ------
    ValueError
        Naming the joints the feedback lacks, or when no feedback falls within the run.

    """
    feedback_names = list(feedback_names)
    missing = [name for name in joint_names if name not in feedback_names]
    if missing:
        raise ValueError(f'the feedback has no joint {missing[0]!r} (it has '
                         f'{feedback_names}, the command {list(joint_names)})')
    order = [feedback_names.index(name) for name in joint_names]
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    sort = np.argsort(stamps_ns, kind='stable')
    stamps_ns, actual = stamps_ns[sort], np.asarray(feedback_positions, dtype=float)[sort][
        :, order]
    grid, positions, velocities = executed_command(plans)
    period_ns = int(np.median(np.diff(stamps_ns))) if stamps_ns.size > 1 else 0
    used = stamps_ns >= grid[0]
    if not np.any(used):
        raise ValueError('no feedback sample falls after the first plan starts')
    origin = grid[0]
    curve = CubicHermiteSpline((grid - origin) * 1e-9, positions, velocities, axis=0,
                               extrapolate=False)
    times = (stamps_ns[used] - origin) * 1e-9
    held = times > curve.x[-1]
    commanded = curve(np.minimum(times, curve.x[-1]))
    commanded_velocity = curve(np.minimum(times, curve.x[-1]), 1)
    commanded_velocity[held] = velocities[-1]
    gaps = tuple(((start - origin) * 1e-9, length * 1e-9)
                 for start, length in feedback_gaps(stamps_ns[used], period_ns))
    return FeedbackRun(tuple(joint_names), times, commanded, commanded_velocity,
                       actual[used], (grid - origin) * 1e-9, velocities, period_ns * 1e-9,
                       int(stamps_ns.size), gaps)

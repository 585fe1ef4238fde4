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
One planning request as the planner node sees it.

Joint-space waypoints, an optional total time, and the state the running plan commands
when the new plan takes over.

ROS-free: the node only turns messages into these arrays and the result back into
messages. Every returned plan has been verified on its servo-period samples, and for a
platform also against the stroke range.
"""

from dataclasses import dataclass, replace
import math

import numpy as np

from .parts import plan_in_parts
from .planner import Plan, plan, PlanStatus
from .problem import Boundary, Mode, Problem, ProblemError
from .sqp import SolverOptions


@dataclass(frozen=True)
class MotionState:
    """Position, velocity and acceleration of every joint, shape (N,) each, SI."""

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    @classmethod
    def of_plan(cls, result: Plan, offset: float) -> 'MotionState':
        """Return what a plan commands ``offset`` s after its start (held after its end)."""
        if offset >= result.execution_time:
            end = result.spline
            return cls(end.positions[-1].copy(), end.velocities[-1].copy(),
                       end.accelerations[-1].copy())
        poly = result.spline.ppoly()
        offset = max(offset, 0.0)
        return cls(poly(offset), poly(offset, 1), poly(offset, 2))


def check_waypoints(waypoints, max_waypoints: int) -> np.ndarray:
    """Validate joint-space waypoints of shape (m, N); raise ProblemError naming the index."""
    waypoints = np.asarray(waypoints, dtype=float)
    if waypoints.ndim != 2 or waypoints.shape[0] < 1:
        raise ProblemError(f'waypoints: expected a (m, N) array, got shape {waypoints.shape}')
    if waypoints.shape[0] > max_waypoints:
        raise ProblemError(f'waypoints: {waypoints.shape[0]} waypoints exceed max_waypoints '
                           f'{max_waypoints}')
    bad = np.argwhere(~np.isfinite(waypoints))
    if bad.size:
        raise ProblemError(f'waypoints: non-finite value at waypoint {bad[0][0]}, '
                           f'joint {bad[0][1]}')
    same = np.flatnonzero(np.all(np.diff(waypoints, axis=0) == 0, axis=1))
    if same.size:
        raise ProblemError(f'waypoints: waypoints {same[0]} and {same[0] + 1} are identical')
    return waypoints


def _round_up(duration, period):
    return math.ceil(duration / period - 1e-9) * period


def plan_request(settings, waypoints, requested_time=None, start: MotionState = None,
                 options: SolverOptions = SolverOptions(), cycle=None) -> Plan:
    """
    Plan joint-space waypoints with the node's settings.

    Parameters
    ----------
    settings : PlannerSettings
        The node's validated parameters.
    waypoints : ndarray, shape (m, N)
        Via points, SI.
    requested_time : float, optional
        T in s for this request; ``settings.execution_time`` otherwise.
    start : MotionState, optional
        The commanded state when this plan takes over. It becomes the first via point and
        the start velocity and acceleration, so the command stays C2 across the switch
        (dropped as a via point when the first waypoint already is that position).
    options : SolverOptions
        Solver settings.
    cycle : float, optional
        Nominal time between consecutive waypoints, s; then T is (m - 1) cycles and a
        plan in parts keeps every junction at its nominal time.

    Returns
    -------
    Plan
        ``OK`` and verified, or not ``OK`` with the reason in its message. With
        ``on_infeasible = extend_time`` an infeasible T is replaced by the minimum
        feasible T, and the message says so.

    """
    waypoints = check_waypoints(waypoints, settings.max_waypoints)
    zeros = np.zeros(waypoints.shape[1])
    boundary = Boundary(zeros, zeros, zeros, zeros)
    if start is not None:
        boundary = replace(boundary, start_velocity=start.velocities,
                           start_acceleration=start.accelerations)
        if not np.allclose(waypoints[0], start.positions, rtol=0, atol=1e-12):
            waypoints = np.vstack([start.positions, waypoints])
    if waypoints.shape[0] < 2:
        raise ProblemError('waypoints: need at least 2 via points (or 1 after the current '
                           'position)')
    times = None
    if cycle:
        times = np.arange(waypoints.shape[0]) * cycle
        requested_time = float(times[-1])
    duration = _round_up(requested_time or settings.execution_time, settings.servo_period)
    problem = Problem(waypoints, settings.limits, mode=settings.mode,
                      execution_time=duration if settings.mode is Mode.FIXED_TIME else None,
                      boundary=boundary, weights=settings.weights,
                      min_interval=settings.min_interval, servo_period=settings.servo_period,
                      joint_names=settings.joint_names)
    result = _solve(problem, settings, options, times)
    if (result.status is PlanStatus.INFEASIBLE and settings.on_infeasible == 'extend_time'
            and problem.mode is Mode.FIXED_TIME):
        minimum = result.min_feasible_time or _minimum_time(problem, options)
        extended = _round_up(minimum, settings.servo_period)
        while True:
            retry = plan(replace(problem, execution_time=extended), options=options)
            if retry.feasible or extended > 4 * minimum:
                break
            extended = _round_up(extended * 1.01, settings.servo_period)
        result = replace(retry, message=f'extended T from {duration:g} s to {extended:g} s '
                                        f'(minimum feasible): {retry.message}',
                         min_feasible_time=minimum)
    return _check_strokes(result, settings)


def _solve(problem, settings, options, times):
    gaps = problem.waypoints.shape[0] - 1
    if settings.part_size and gaps > settings.part_size and problem.mode is Mode.FIXED_TIME:
        return plan_in_parts(problem, settings.part_size, times, options)
    return plan(problem, options=options)


def _minimum_time(problem, options):
    return plan(replace(problem, mode=Mode.MIN_TIME, execution_time=None),
                options=options).execution_time


def _check_strokes(result, settings):
    """Reject a feasible plan whose samples leave the platform's stroke range."""
    geometry = settings.platform
    if not result.feasible or geometry is None:
        return result
    positions = result.samples.positions
    for bound, name, bad in ((geometry.stroke_max, 'stroke_max', positions > geometry.stroke_max),
                             (geometry.stroke_min, 'stroke_min', positions < geometry.stroke_min)):
        if np.any(bad):
            index, leg = np.argwhere(bad)[0]
            return replace(result, status=PlanStatus.INFEASIBLE,
                           message=f'sample {index}: {settings.joint_names[leg]} stroke '
                                   f'{positions[index, leg]:.6g} m is beyond {name} {bound:g} m')
    return result

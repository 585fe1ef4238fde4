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
The trajectories users would pick instead, sampled like ours (``make bench``, experiment).

- clamped cubic splines through the via points, at uniform knot times or at times
  proportional to the largest joint distance;
- TOPP-RA (pip ``toppra``): time-optimal under velocity and acceleration limits along the
  cubic spline path through the via points, retimed uniformly to a given duration;
- Ruckig (pip ``ruckig``, community edition): jerk-limited, stopping at every via point.

toppra and ruckig are benchmark extras (``pip install .[bench]``), imported only here.
"""

import numpy as np
from scipy.interpolate import CubicSpline

from .core.problem import Limits
from .core.sampling import sample_times, Samples


def _with_jerk(times, positions, velocities, accelerations) -> Samples:
    return Samples(times, positions, velocities, accelerations,
                   np.gradient(accelerations, times, axis=0))


def cubic_spline_samples(times, waypoints, period) -> Samples:
    """Sample the clamped (rest-to-rest) cubic spline through ``waypoints`` at ``times``."""
    spline = CubicSpline(times, waypoints, bc_type='clamped')
    grid = sample_times(float(times[-1]), period)
    return Samples(grid, spline(grid), spline(grid, 1), spline(grid, 2), spline(grid, 3))


def uniform_times(waypoints, duration) -> np.ndarray:
    return np.linspace(0.0, duration, waypoints.shape[0])


def proportional_times(waypoints, duration) -> np.ndarray:
    """Knot times proportional to the largest joint distance of each gap."""
    gaps = np.max(np.abs(np.diff(waypoints, axis=0)), axis=1)
    gaps = np.maximum(gaps, 1e-3 * gaps.max())
    return np.concatenate([[0.0], np.cumsum(gaps)]) * duration / gaps.sum()


def _toppra_trajectory(waypoints, limits: Limits):
    import toppra
    from toppra import algorithm, constraint
    path = toppra.SplineInterpolator(np.linspace(0.0, 1.0, waypoints.shape[0]), waypoints)
    constraints = [
        constraint.JointVelocityConstraint(np.column_stack([-limits.velocity,
                                                            limits.velocity])),
        constraint.JointAccelerationConstraint(np.column_stack([-limits.acceleration,
                                                                limits.acceleration]))]
    return algorithm.TOPPRA(constraints, path,
                            parametrizer='ParametrizeConstAccel').compute_trajectory()


def toppra_minimum_time(waypoints, limits: Limits) -> float:
    """TOPP-RA's time-optimal duration under the velocity and acceleration limits, s."""
    return float(_toppra_trajectory(waypoints, limits).duration)


def toppra_samples(waypoints, limits: Limits, duration, period) -> Samples:
    """TOPP-RA's time-optimal trajectory, slowed uniformly to ``duration`` (s)."""
    trajectory = _toppra_trajectory(waypoints, limits)
    scale = trajectory.duration / duration
    grid = sample_times(duration, period)
    inner = np.minimum(grid * scale, trajectory.duration)
    return _with_jerk(grid, trajectory(inner), trajectory(inner, 1) * scale,
                      trajectory(inner, 2) * scale**2)


def _ruckig_segments(waypoints, limits: Limits, durations=None):
    from ruckig import InputParameter, Result, Ruckig, Trajectory
    joints = waypoints.shape[1]
    generator = Ruckig(joints)
    segments = []
    for index in range(waypoints.shape[0] - 1):
        request = InputParameter(joints)
        request.current_position = waypoints[index].tolist()
        request.target_position = waypoints[index + 1].tolist()
        request.max_velocity = limits.velocity.tolist()
        request.max_acceleration = limits.acceleration.tolist()
        request.max_jerk = limits.jerk.tolist()
        if durations is not None:
            request.minimum_duration = float(durations[index])
        trajectory = Trajectory(joints)
        result = generator.calculate(request, trajectory)
        if result not in (Result.Working, Result.Finished):
            raise RuntimeError(f'ruckig: segment {index}: {result}')
        segments.append(trajectory)
    return segments


def ruckig_minimum_time(waypoints, limits: Limits) -> float:
    """Ruckig's time-optimal duration, stopping at every via point, s."""
    return float(sum(s.duration for s in _ruckig_segments(waypoints, limits)))


def ruckig_samples(waypoints, limits: Limits, duration, period) -> Samples:
    """
    Ruckig stopping at every via point, each segment stretched to fill ``duration``.

    Every segment gets its time-optimal duration times T / (sum of them), as Ruckig's
    ``minimum_duration``; the samples are taken on one 1 ms grid across the segments.
    """
    fastest = np.array([s.duration for s in _ruckig_segments(waypoints, limits)])
    segments = _ruckig_segments(waypoints, limits, fastest * duration / fastest.sum())
    starts = np.concatenate([[0.0], np.cumsum([s.duration for s in segments])])
    grid = sample_times(float(starts[-1]), period)
    which = np.clip(np.searchsorted(starts, grid, side='right') - 1, 0, len(segments) - 1)
    states = [segments[k].at_time(float(t - starts[k])) for k, t in zip(which, grid)]
    positions, velocities, accelerations = (np.array([s[i] for s in states]) for i in range(3))
    return _with_jerk(grid, positions, velocities, accelerations)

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
Inputs of a joint-space planning problem: via points, limits, boundary conditions, mode.

Everything here is plain data, validated once at construction. Positions and limits are
in any consistent units (SI in every ROS interface: m or rad, per second powers); times
are in seconds.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import enum

import numpy as np


class ProblemError(ValueError):
    """A planning input is invalid; the message names the field and the reason."""


#: Longest T a problem may have by default, s: its plan has T / servo_period + 1 samples
#: (600 001 at 1 ms, 115 MB of positions to jerks for 6 joints), so this bounds memory.
MAX_EXECUTION_TIME = 600.0


class Mode(str, enum.Enum):
    """What the optimiser minimises (paper Eq. 13-14 and its time-jerk variant)."""

    FIXED_TIME = 'fixed_time'
    MIN_TIME = 'min_time'
    TIME_JERK = 'time_jerk'

    @classmethod
    def parse(cls, value: str) -> 'Mode':
        try:
            return cls(value)
        except ValueError:
            choices = ', '.join(m.value for m in cls)
            raise ProblemError(
                f'mode: unknown mode {value!r}, expected one of {choices}') from None


def _float_array(name, value, shape=None):
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ProblemError(f'{name}: expected numbers, got {value!r}') from None
    if shape is not None and array.shape != shape:
        raise ProblemError(f'{name}: expected shape {shape}, got {array.shape}')
    if not np.all(np.isfinite(array)):
        index = np.argwhere(~np.isfinite(array))[0]
        raise ProblemError(f'{name}: non-finite value at index {tuple(int(i) for i in index)}')
    array.setflags(write=False)
    return array


def _array_repr(array):
    return repr(np.asarray(array).tolist())


def check_waypoints(waypoints, max_waypoints: int | None = None) -> np.ndarray:
    """
    Validate joint-space waypoints of shape (m, N); raise ProblemError naming the index.

    The one check of a request's via points, for the node and the problem files alike:
    finite, at most ``max_waypoints`` (when given), no two consecutive ones identical.
    """
    waypoints = np.asarray(waypoints, dtype=float)
    if waypoints.ndim != 2:
        raise ProblemError(f'waypoints: expected a (m, N) array, got shape {waypoints.shape}')
    if waypoints.shape[0] < 1:
        raise ProblemError('waypoints: the request has no waypoints')
    if max_waypoints is not None and waypoints.shape[0] > max_waypoints:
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


def check_travel_time(waypoints, velocity_limits, joint_names, max_execution_time):
    """Refuse via points whose travel at the velocity limits alone exceeds the longest T."""
    travel = np.abs(np.diff(waypoints, axis=0)).sum(axis=0)
    shortest = travel / velocity_limits
    j = int(np.argmax(shortest))
    if shortest[j] > max_execution_time:
        raise ProblemError(
            f'waypoints: {joint_names[j]} travels {travel[j]:.6g} in all, which takes at least '
            f'{shortest[j]:.6g} s at its velocity limit {velocity_limits[j]:g}, beyond '
            f'max_execution_time {max_execution_time:g} s')


@dataclass(frozen=True, repr=False)
class Limits:
    """Per-joint kinematic limits VC, WC, JC of paper Eq. 14 (units/s, units/s^2, units/s^3)."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    def __post_init__(self):
        for name in ('velocity', 'acceleration', 'jerk'):
            array = _float_array(f'limits.{name}', getattr(self, name))
            if array.ndim != 1 or array.size == 0:
                raise ProblemError(f'limits.{name}: expected a list with one value per joint')
            bad = np.flatnonzero(array <= 0)
            if bad.size:
                raise ProblemError(
                    f'limits.{name}: must be positive, joint {int(bad[0])} is {array[bad[0]]:g}')
            object.__setattr__(self, name, array)
        sizes = {self.velocity.size, self.acceleration.size, self.jerk.size}
        if len(sizes) != 1:
            raise ProblemError(
                'limits: velocity, acceleration and jerk must have one value per joint, got '
                f'{self.velocity.size}, {self.acceleration.size}, {self.jerk.size}')

    @property
    def joint_count(self) -> int:
        return self.velocity.size

    def as_rows(self) -> np.ndarray:
        """Return the limits as an array of shape (3, N): velocity, acceleration, jerk."""
        return np.stack([self.velocity, self.acceleration, self.jerk])

    def __repr__(self):
        return (f'Limits(velocity={_array_repr(self.velocity)}, '
                f'acceleration={_array_repr(self.acceleration)}, jerk={_array_repr(self.jerk)})')


LIMIT_NAMES = ('velocity', 'acceleration', 'jerk')


@dataclass(frozen=True, repr=False)
class Boundary:
    """Start and end velocity and acceleration per joint (paper Eq. 5); zero by default."""

    start_velocity: np.ndarray
    start_acceleration: np.ndarray
    end_velocity: np.ndarray
    end_acceleration: np.ndarray

    @classmethod
    def at_rest(cls, joint_count: int) -> 'Boundary':
        zeros = np.zeros(joint_count)
        return cls(zeros, zeros, zeros, zeros)

    def __post_init__(self):
        names = ('start_velocity', 'start_acceleration', 'end_velocity', 'end_acceleration')
        arrays = [_float_array(f'boundary.{name}', getattr(self, name)) for name in names]
        if len({a.shape for a in arrays}) != 1 or arrays[0].ndim != 1:
            raise ProblemError('boundary: every entry must have one value per joint')
        for name, array in zip(names, arrays):
            object.__setattr__(self, name, array)

    @property
    def is_at_rest(self) -> bool:
        return self.starts_at_rest and not (np.any(self.end_velocity)
                                            or np.any(self.end_acceleration))

    @property
    def starts_at_rest(self) -> bool:
        return not (np.any(self.start_velocity) or np.any(self.start_acceleration))

    def __repr__(self):
        return (f'Boundary(start_velocity={_array_repr(self.start_velocity)}, '
                f'start_acceleration={_array_repr(self.start_acceleration)}, '
                f'end_velocity={_array_repr(self.end_velocity)}, '
                f'end_acceleration={_array_repr(self.end_acceleration)})')


@dataclass(frozen=True)
class Weights:
    """Weights k_T and k_J of the time-jerk objective k_T * T + k_J * integral of jerk^2."""

    time: float = 0.5
    jerk: float = 0.5

    def __post_init__(self):
        for name in ('time', 'jerk'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ProblemError(f'weights.{name}: must be finite and >= 0, got {value!r}')
        if self.time == 0 or self.jerk == 0:
            raise ProblemError('weights: time and jerk weights must both be positive')


@dataclass(frozen=True, repr=False)
class Anchoring:
    """
    Nominal times of the real via points and how far a plan may move them (issue #8).

    Attributes
    ----------
    nominal_times : ndarray, shape (m,)
        Time of every real via point in s, from 0, strictly increasing; the last one is T.
    tolerance : float or ndarray, shape (m,)
        Largest allowed |t_k - nominal_k| of every real knot (or of each), s; 0 keeps the
        nominal times exactly (only the virtual knots move), ``inf`` leaves them free. The
        first and last via points are always at 0 and T.
    weight : float
        Penalty on the sum of squared deviations, added to the jerk integral (objective
        units per s^2); 0 for none.

    """

    nominal_times: np.ndarray
    tolerance: float = 0.0
    weight: float = 0.0

    def __post_init__(self):
        times = _float_array('nominal_times', self.nominal_times)
        if times.ndim != 1 or times.size < 2:
            raise ProblemError('nominal_times: expected one time per via point, at least 2')
        if times[0] != 0:
            raise ProblemError(f'nominal_times: must start at 0 s, got {times[0]:g}')
        gaps = np.diff(times)
        if np.any(gaps <= 0):
            index = int(np.flatnonzero(gaps <= 0)[0])
            raise ProblemError(f'nominal_times: must increase, point {index + 1} is at '
                               f'{times[index + 1]:g} s after {times[index]:g} s')
        object.__setattr__(self, 'nominal_times', times)
        tolerance = np.array(self.tolerance, dtype=float) if not isinstance(
            self.tolerance, bool) else np.array(np.nan)
        if tolerance.shape not in ((), times.shape) or not np.all(tolerance >= 0):
            raise ProblemError(f'retiming_tolerance: must be a number >= 0 or one per via '
                               f'point, got {self.tolerance!r}')
        if tolerance.ndim:
            tolerance.setflags(write=False)
            object.__setattr__(self, 'tolerance', tolerance)
        weight = self.weight
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not (
                np.isfinite(weight) and weight >= 0):
            raise ProblemError(f'retiming_weight: must be a number >= 0, got {weight!r}')

    @property
    def duration(self) -> float:
        return float(self.nominal_times[-1])

    def __repr__(self):
        tolerance = _array_repr(self.tolerance) if np.ndim(self.tolerance) else self.tolerance
        return (f'Anchoring(nominal_times={_array_repr(self.nominal_times)}, '
                f'tolerance={tolerance!r}, weight={self.weight!r})')

    @property
    def tolerances(self) -> np.ndarray:
        """Return the tolerance of every via point, s, shape (m,)."""
        return np.broadcast_to(np.asarray(self.tolerance, dtype=float),
                               self.nominal_times.shape)

    @property
    def is_free(self) -> bool:
        return bool(np.all(self.tolerances[1:-1] == np.inf)) and self.weight == 0


@dataclass(frozen=True, repr=False)
class Problem:
    """
    A joint-space planning problem (paper Sec. II).

    Parameters
    ----------
    waypoints : ndarray, shape (m, N)
        Real via points q for N joints, m >= 2. The spline adds two virtual knots, the 2nd
        and the second-last, so it has n = m + 2 knots and n - 1 intervals.
    limits : Limits
        Per-joint velocity, acceleration and jerk limits.
    mode : Mode
        ``fixed_time`` (paper Eq. 13-14), ``min_time`` or ``time_jerk``.
    execution_time : float or None
        Total time T in s (paper Eq. 14); required for ``fixed_time``.
    boundary : Boundary
        Start and end velocity and acceleration (paper Eq. 5).
    weights : Weights
        Objective weights for ``time_jerk``.
    min_interval : float
        Lower bound w on every interval h_i, in s (paper Eq. 14).
    servo_period : float
        Period of the dense samples on which limits are verified, in s.
    joint_names : tuple of str
        One name per joint.
    anchoring : Anchoring or None
        Nominal via-point times and the retiming tolerance (``fixed_time`` only; T is then
        the last nominal time).
    max_execution_time : float
        Longest T in s that may be asked for or planned; it bounds the plan's samples to
        ``max_execution_time / servo_period + 1``. A path whose travel at the velocity
        limits alone takes longer is refused before solving.

    """

    waypoints: np.ndarray
    limits: Limits
    mode: Mode = Mode.FIXED_TIME
    execution_time: float | None = None
    boundary: Boundary | None = None
    weights: Weights = field(default_factory=Weights)
    min_interval: float = 0.001
    servo_period: float = 0.001
    joint_names: tuple = ()
    anchoring: Anchoring | None = None
    max_execution_time: float = MAX_EXECUTION_TIME

    def __post_init__(self):
        waypoints = _float_array('waypoints', self.waypoints)
        if waypoints.ndim != 2:
            raise ProblemError(
                f'waypoints: expected a list of points, each with one value per joint, '
                f'got an array of shape {waypoints.shape}')
        point_count, joint_count = waypoints.shape
        if point_count < 2:
            raise ProblemError(f'waypoints: need at least 2 via points, got {point_count}')
        if joint_count != self.limits.joint_count:
            raise ProblemError(
                f'waypoints: each point has {joint_count} values but limits are given for '
                f'{self.limits.joint_count} joints')
        object.__setattr__(self, 'waypoints', waypoints)
        object.__setattr__(self, 'mode', Mode.parse(self.mode) if isinstance(self.mode, str)
                           else self.mode)
        names = tuple(self.joint_names) or tuple(f'joint_{j + 1}' for j in range(joint_count))
        if len(names) != joint_count:
            raise ProblemError(
                f'joint_names: got {len(names)} names for {joint_count} joints')
        if len(set(names)) != len(names):
            raise ProblemError(f'joint_names: duplicate names in {list(names)}')
        object.__setattr__(self, 'joint_names', names)
        boundary = self.boundary or Boundary.at_rest(joint_count)
        if boundary.start_velocity.size != joint_count:
            raise ProblemError(
                f'boundary: expected {joint_count} values per entry, '
                f'got {boundary.start_velocity.size}')
        object.__setattr__(self, 'boundary', boundary)
        self._check_boundary_within_limits()
        for name in ('min_interval', 'servo_period', 'max_execution_time'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ProblemError(f'{name}: must be a positive number of seconds, got {value!r}')
        self._check_anchoring()
        self._check_execution_time()
        self._check_travel_time()

    def _check_anchoring(self):
        anchoring = self.anchoring
        if anchoring is None:
            return
        if self.mode is not Mode.FIXED_TIME:
            raise ProblemError(f'anchoring: nominal times need mode fixed_time, got '
                               f'{self.mode.value}')
        if anchoring.nominal_times.size != self.waypoints.shape[0]:
            raise ProblemError(f'nominal_times: expected {self.waypoints.shape[0]} times (one '
                               f'per via point), got {anchoring.nominal_times.size}')
        if self.execution_time is None:
            object.__setattr__(self, 'execution_time', anchoring.duration)
        elif abs(self.execution_time - anchoring.duration) > 1e-9:
            raise ProblemError(f'execution_time: {self.execution_time:g} s differs from the '
                               f'last nominal time {anchoring.duration:g} s')
        gaps = np.diff(anchoring.nominal_times)
        shortest = np.full(gaps.size, self.min_interval)
        shortest[[0, -1]] += self.min_interval
        if gaps.size == 1:
            shortest[0] = 3 * self.min_interval
        if np.any(gaps < shortest):
            index = int(np.flatnonzero(gaps < shortest)[0])
            raise ProblemError(f'nominal_times: gap {index} of {gaps[index]:g} s is shorter '
                               f'than its {shortest[index]:g} s of min_interval')

    def _check_boundary_within_limits(self):
        checks = (('start_velocity', self.limits.velocity),
                  ('end_velocity', self.limits.velocity),
                  ('start_acceleration', self.limits.acceleration),
                  ('end_acceleration', self.limits.acceleration))
        for name, limit in checks:
            value = getattr(self.boundary, name)
            bad = np.flatnonzero(np.abs(value) > limit)
            if bad.size:
                j = int(bad[0])
                raise ProblemError(
                    f'boundary.{name}: joint {self.joint_names[j]} is {value[j]:g}, beyond its '
                    f'limit {limit[j]:g}')

    def _check_execution_time(self):
        T = self.execution_time
        if T is None:
            if self.mode is Mode.FIXED_TIME:
                raise ProblemError('execution_time: required for mode fixed_time')
            return
        if not (isinstance(T, (int, float)) and np.isfinite(T) and T > 0):
            raise ProblemError(f'execution_time: must be a positive number of seconds, got {T!r}')
        if T > self.max_execution_time:
            raise ProblemError(
                f'execution_time: {T:g} s is beyond max_execution_time '
                f'{self.max_execution_time:g} s (a plan has one sample every servo_period '
                f'{self.servo_period:g} s)')
        shortest = self.interval_count * self.min_interval
        if T < shortest:
            raise ProblemError(
                f'execution_time: {T:g} s is shorter than {self.interval_count} intervals of '
                f'min_interval {self.min_interval:g} s ({shortest:g} s)')

    def _check_travel_time(self):
        check_travel_time(self.waypoints, self.limits.velocity, self.joint_names,
                          self.max_execution_time)

    @property
    def joint_count(self) -> int:
        return self.waypoints.shape[1]

    @property
    def knot_count(self) -> int:
        """Knot count n = m + 2: the real via points and the two virtual knots."""
        return self.waypoints.shape[0] + 2

    @property
    def interval_count(self) -> int:
        return self.knot_count - 1

    def __repr__(self):
        return (f'Problem(waypoints={_array_repr(self.waypoints)}, limits={self.limits!r}, '
                f'mode={self.mode.value!r}, execution_time={self.execution_time!r}, '
                f'boundary={self.boundary!r}, weights={self.weights!r}, '
                f'min_interval={self.min_interval!r}, servo_period={self.servo_period!r}, '
                f'joint_names={self.joint_names!r}, anchoring={self.anchoring!r}, '
                f'max_execution_time={self.max_execution_time!r})')

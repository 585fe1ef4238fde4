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
Tracking-error analysis of a run, per actuator and as platform pose.

The pose comes from forward kinematics of the commanded and of the actual leg lengths.

Input is the servo's log as arrays (SI). The command's acceleration and jerk are the
central differences of the commanded velocity at the servo period.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .stewart import forward_kinematics, StewartGeometry


@dataclass(frozen=True)
class PoseError:
    """Commanded minus actual pose: max and mean |error| (roll, pitch, yaw; x, y, z)."""

    rotation_max_deg: np.ndarray
    rotation_mean_deg: np.ndarray
    translation_max_mm: np.ndarray
    translation_mean_mm: np.ndarray
    roll_error_deg: np.ndarray


@dataclass(frozen=True)
class TrackingReport:
    """
    Tracking statistics of one run; arrays are per joint unless said otherwise.

    Attributes
    ----------
    error_max, error_mean, error_rms : ndarray
        |commanded - actual| position, m.
    peaks : ndarray, shape (3, N)
        Largest |velocity|, |acceleration|, |jerk| of the command.
    ratios : ndarray or None, shape (3, N)
        ``peaks`` over the limits recorded with the run.
    jerk_integral : ndarray
        Integral of the command's jerk^2, m^2/s^5.
    pose : PoseError or None
        With a platform geometry: the pose error from forward kinematics.

    """

    joint_names: tuple
    times: np.ndarray
    error_max: np.ndarray
    error_mean: np.ndarray
    error_rms: np.ndarray
    peaks: np.ndarray
    ratios: np.ndarray | None
    jerk_integral: np.ndarray
    pose: PoseError | None
    jerks: np.ndarray
    errors: np.ndarray
    jerk_times: np.ndarray


def command_derivatives(times, velocities):
    """Acceleration and jerk of the command by central differences, shape (k, N) each."""
    acceleration = np.gradient(velocities, times, axis=0)
    return acceleration, np.gradient(acceleration, times, axis=0)


def pose_error(geometry: StewartGeometry, commanded_strokes, actual_strokes) -> PoseError:
    """Forward kinematics of both leg-length histories and the difference of the poses."""
    home = geometry.home_leg_lengths
    commanded_position, commanded_quaternion = forward_kinematics(geometry,
                                                                  commanded_strokes + home)
    actual_position, actual_quaternion = forward_kinematics(
        geometry, actual_strokes + home, commanded_position, commanded_quaternion)
    commanded_rpy = Rotation.from_quat(commanded_quaternion).as_euler('xyz', degrees=True)
    actual_rpy = Rotation.from_quat(actual_quaternion).as_euler('xyz', degrees=True)
    rotation = (commanded_rpy - actual_rpy + 180.0) % 360.0 - 180.0
    translation = (commanded_position - actual_position) * 1e3
    return PoseError(np.max(np.abs(rotation), axis=0), np.mean(np.abs(rotation), axis=0),
                     np.max(np.abs(translation), axis=0), np.mean(np.abs(translation), axis=0),
                     rotation[:, 0])


def tracking_report(joint_names, times, commanded_positions, commanded_velocities,
                    actual_positions, limits=None, geometry=None,
                    command=None) -> TrackingReport:
    """
    Summarise a run.

    Parameters
    ----------
    joint_names : sequence of str
        One per column.
    times : ndarray, shape (k,)
        Sample times, s.
    commanded_positions, commanded_velocities, actual_positions : ndarray, shape (k, N)
        The servo log, SI.
    limits : Limits, optional
        The limits the run was planned with.
    geometry : StewartGeometry, optional
        For the pose error (columns are the six legs' strokes).
    command : (ndarray, ndarray), optional
        The command's own times (s) and velocities when the samples are the feedback's
        (another rate, jitter, gaps): its peaks and jerk come from these instead.

    Returns
    -------
    TrackingReport

    """
    errors = commanded_positions - actual_positions
    magnitude = np.abs(errors)
    command_times, command_velocities = command or (times, commanded_velocities)
    acceleration, jerk = command_derivatives(command_times, command_velocities)
    peaks = np.stack([np.max(np.abs(x), axis=0)
                      for x in (command_velocities, acceleration, jerk)])
    ratios = None if limits is None else peaks / limits.as_rows()
    pose = None if geometry is None else pose_error(geometry, commanded_positions,
                                                    actual_positions)
    return TrackingReport(tuple(joint_names), times, magnitude.max(axis=0),
                          magnitude.mean(axis=0), np.sqrt(np.mean(errors**2, axis=0)), peaks,
                          ratios, np.trapezoid(jerk**2, command_times, axis=0), pose, jerk,
                          errors, command_times)

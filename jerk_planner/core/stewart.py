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
Kinematics of a 6-6 Stewart platform: poses to leg lengths and back (paper Sec. II, Step 2).

Frames follow REP 103: metres and radians, the base frame fixed, z up. A pose is the
platform frame's position in the base frame and its orientation as a unit quaternion in
geometry_msgs order (x, y, z, w). Leg i joins base anchor a_i (base frame) to platform
anchor b_i (platform frame), so its length is L_i = |p + R b_i - a_i|. The actuator
coordinate is the stroke, L_i minus the leg length at the home pose.

Rotations use ``scipy.spatial.transform.Rotation``.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .problem import ProblemError

LEG_COUNT = 6


class KinematicsError(ValueError):
    """A pose or leg-length set the platform cannot take; the message says which and why."""


@dataclass(frozen=True, repr=False)
class StewartGeometry:
    """
    A 6-6 Stewart platform.

    Attributes
    ----------
    base_anchors : ndarray, shape (6, 3)
        Base joint centres a_i in the base frame, m.
    platform_anchors : ndarray, shape (6, 3)
        Platform joint centres b_i in the platform frame, m.
    home_position : ndarray, shape (3,)
        Platform frame origin at the home pose, in the base frame, m.
    stroke_min, stroke_max : float
        Actuator stroke range relative to the home leg length, m (stroke_min < 0 < stroke_max).
    max_condition : float
        Largest admissible condition number of the inverse Jacobian (with its angular columns
        scaled by the platform radius); beyond it a pose counts as near-singular.

    """

    base_anchors: np.ndarray
    platform_anchors: np.ndarray
    home_position: np.ndarray
    stroke_min: float
    stroke_max: float
    max_condition: float = 100.0

    def __post_init__(self):
        for name, shape in (('base_anchors', (LEG_COUNT, 3)), ('platform_anchors', (LEG_COUNT, 3)),
                            ('home_position', (3,))):
            array = np.array(getattr(self, name), dtype=float)
            if array.size == np.prod(shape):
                array = array.reshape(shape)
            if array.shape != shape or not np.all(np.isfinite(array)):
                raise ProblemError(f'platform.{name}: expected {np.prod(shape)} finite numbers '
                                   f'(shape {shape}), got shape {array.shape}')
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        if not (self.stroke_min < 0 < self.stroke_max):
            raise ProblemError(f'platform.stroke_min/stroke_max: need stroke_min < 0 < '
                               f'stroke_max, got {self.stroke_min:g}, {self.stroke_max:g}')
        if not self.max_condition > 1:
            raise ProblemError(f'platform.max_condition: must be > 1, got {self.max_condition}')
        home = self.home_leg_lengths
        if np.any(home + self.stroke_min <= 0):
            raise ProblemError('platform.stroke_min: would make a leg shorter than zero')

    @classmethod
    def symmetric(cls, base_radius, platform_radius, base_pair_separation,
                  platform_pair_separation, home_height, stroke_min, stroke_max,
                  max_condition=100.0) -> 'StewartGeometry':
        """
        Build the usual symmetric layout from radii and pair separation angles.

        Base anchors sit in pairs centred at 0, 120 and 240 degrees about z, each pair
        ``base_pair_separation`` rad apart; platform anchors in pairs centred at 60, 180 and
        300 degrees. Leg i joins the base anchor to the nearer platform anchor of the
        neighbouring pair, so the legs cross in the familiar zig-zag.
        """
        index = np.arange(LEG_COUNT)
        sign = np.where(index % 2 == 0, -1.0, 1.0)
        centre = np.radians(120.0) * (index // 2)
        base_angle = centre + sign * base_pair_separation / 2
        platform_angle = centre + sign * (np.radians(60.0) - platform_pair_separation / 2)

        def ring(radius, angle):
            return np.column_stack([radius * np.cos(angle), radius * np.sin(angle),
                                    np.zeros(LEG_COUNT)])

        return cls(ring(base_radius, base_angle), ring(platform_radius, platform_angle),
                   np.array([0.0, 0.0, home_height]), stroke_min, stroke_max, max_condition)

    @property
    def home_leg_lengths(self) -> np.ndarray:
        """Leg lengths at the home pose, shape (6,), m."""
        return leg_lengths(self, self.home_position, np.array([0.0, 0.0, 0.0, 1.0]))[0]

    @property
    def characteristic_length(self) -> float:
        """Platform radius, m: the length that makes the Jacobian's columns commensurate."""
        return float(np.max(np.linalg.norm(self.platform_anchors[:, :2], axis=1)))

    def __repr__(self):
        return (f'StewartGeometry(base_anchors={self.base_anchors.tolist()!r}, '
                f'platform_anchors={self.platform_anchors.tolist()!r}, '
                f'home_position={self.home_position.tolist()!r}, '
                f'stroke_min={self.stroke_min!r}, stroke_max={self.stroke_max!r}, '
                f'max_condition={self.max_condition!r})')


def _as_batch(positions, quaternions):
    positions = np.atleast_2d(np.asarray(positions, dtype=float))
    quaternions = np.atleast_2d(np.asarray(quaternions, dtype=float))
    if positions.shape[1:] != (3,) or quaternions.shape[1:] != (4,):
        raise KinematicsError(f'poses: expected positions of shape (k, 3) and quaternions of '
                              f'shape (k, 4), got {positions.shape} and {quaternions.shape}')
    if positions.shape[0] != quaternions.shape[0]:
        raise KinematicsError(f'poses: {positions.shape[0]} positions but '
                              f'{quaternions.shape[0]} quaternions')
    return positions, quaternions


def leg_vectors(geometry: StewartGeometry, positions, quaternions) -> np.ndarray:
    """Leg vectors p + R b_i - a_i in the base frame, shape (k, 6, 3), m."""
    positions, quaternions = _as_batch(positions, quaternions)
    rotated = Rotation.from_quat(quaternions).as_matrix() @ geometry.platform_anchors.T
    return positions[:, None, :] + np.swapaxes(rotated, 1, 2) - geometry.base_anchors[None]


def leg_lengths(geometry: StewartGeometry, positions, quaternions) -> np.ndarray:
    """Compute the leg lengths L_i = |p + R b_i - a_i| of k poses, shape (k, 6), m."""
    return np.linalg.norm(leg_vectors(geometry, positions, quaternions), axis=-1)


def strokes(geometry: StewartGeometry, positions, quaternions) -> np.ndarray:
    """Compute the actuator coordinates: leg lengths minus home lengths, shape (k, 6), m."""
    return leg_lengths(geometry, positions, quaternions) - geometry.home_leg_lengths


def inverse_jacobian(geometry: StewartGeometry, positions, quaternions) -> np.ndarray:
    """
    Leg rates from the platform twist: dL/dt = J [v; omega], shape (k, 6, 6).

    v is the platform origin's velocity and omega its angular velocity, both in the base
    frame. Row i is [u_i, (R b_i) x u_i] with u_i the unit vector along leg i.
    """
    positions, quaternions = _as_batch(positions, quaternions)
    vectors = leg_vectors(geometry, positions, quaternions)
    units = vectors / np.linalg.norm(vectors, axis=-1, keepdims=True)
    arms = vectors - positions[:, None, :] + geometry.base_anchors[None]
    return np.concatenate([units, np.cross(arms, units)], axis=-1)


def condition_numbers(geometry: StewartGeometry, positions, quaternions) -> np.ndarray:
    """Condition number of the inverse Jacobian per pose, angular columns scaled, shape (k,)."""
    jacobian = inverse_jacobian(geometry, positions, quaternions)
    jacobian[..., 3:] /= geometry.characteristic_length
    return np.linalg.cond(jacobian)


def outside_stroke_range(geometry: StewartGeometry, stroke):
    """
    Find the first stroke beyond the range, or None if every one is within it.

    Returns (row, leg index, ``'stroke_max'`` or ``'stroke_min'``, that bound in m) for
    ``stroke`` of shape (k, 6), row by row.
    """
    stroke = np.asarray(stroke)
    bad = (stroke > geometry.stroke_max) | (stroke < geometry.stroke_min)
    if not np.any(bad):
        return None
    index, leg = (int(i) for i in np.argwhere(bad)[0])
    above = stroke[index, leg] > geometry.stroke_max
    return (index, leg, 'stroke_max' if above else 'stroke_min',
            geometry.stroke_max if above else geometry.stroke_min)


def check_reachable(geometry: StewartGeometry, positions, quaternions) -> np.ndarray:
    """
    Return the strokes of k poses, or raise if one leaves the stroke range or is singular.

    Raises
    ------
    KinematicsError
        Naming the first bad pose (``poses[i]``), the leg and the limit it breaks.

    """
    stroke = strokes(geometry, positions, quaternions)
    outside = outside_stroke_range(geometry, stroke)
    if outside is not None:
        index, leg, name, bound = outside
        raise KinematicsError(f'poses[{index}]: leg_{leg + 1} stroke {stroke[index, leg]:.6g} m '
                              f'is beyond {name} {bound:.6g} m')
    condition = condition_numbers(geometry, positions, quaternions)
    bad = np.flatnonzero(~(condition <= geometry.max_condition))
    if bad.size:
        raise KinematicsError(
            f'poses[{bad[0]}]: near-singular pose, inverse Jacobian condition number '
            f'{condition[bad[0]]:.4g} exceeds max_condition {geometry.max_condition:g}')
    return stroke


def forward_kinematics(geometry: StewartGeometry, lengths, initial_positions=None,
                       initial_quaternions=None, tolerance=1e-12, max_iterations=50):
    """
    Poses from leg lengths by Newton-Raphson on the inverse kinematics, vectorised.

    Each step solves J [dp; dtheta] = L - L(pose) with the inverse Jacobian and updates
    p += dp, R = exp(dtheta) R. The home pose is the default initial guess.

    Parameters
    ----------
    geometry : StewartGeometry
        The platform.
    lengths : ndarray, shape (k, 6)
        Leg lengths, m.
    initial_positions, initial_quaternions : ndarray, shape (k, 3) and (k, 4), optional
        Initial guesses (x, y, z, w order); the home pose by default.
    tolerance : float
        Largest leg-length residual accepted, m.
    max_iterations : int
        Newton iteration cap.

    Returns
    -------
    positions : ndarray, shape (k, 3)
    quaternions : ndarray, shape (k, 4)

    Raises
    ------
    KinematicsError
        If any pose has not converged within ``max_iterations``: never a silent wrong pose.

    """
    lengths = np.atleast_2d(np.asarray(lengths, dtype=float))
    count = lengths.shape[0]
    if lengths.shape[1:] != (LEG_COUNT,) or not np.all(np.isfinite(lengths)):
        raise KinematicsError(f'leg lengths: expected finite values of shape (k, 6), '
                              f'got {lengths.shape}')
    positions = (np.tile(geometry.home_position, (count, 1)) if initial_positions is None
                 else np.array(initial_positions, dtype=float).reshape(count, 3))
    if initial_quaternions is None:
        initial_quaternions = np.tile([0.0, 0.0, 0.0, 1.0], (count, 1))
    rotation = Rotation.from_quat(np.asarray(initial_quaternions, dtype=float).reshape(count, 4))
    for _ in range(max_iterations):
        quaternions = rotation.as_quat()
        residual = lengths - leg_lengths(geometry, positions, quaternions)
        worst = np.max(np.abs(residual), axis=1)
        active = worst > tolerance
        if not np.any(active):
            return positions, rotation.as_quat(canonical=True)
        jacobian = inverse_jacobian(geometry, positions[active], quaternions[active])
        try:
            step = np.linalg.solve(jacobian, residual[active][..., None])[..., 0]
        except np.linalg.LinAlgError:
            raise KinematicsError('forward kinematics: singular Jacobian on the way') from None
        positions[active] += step[:, :3]
        update = np.zeros((count, 3))
        update[active] = step[:, 3:]
        rotation = Rotation.from_rotvec(update) * rotation
    bad = int(np.flatnonzero(active)[0])
    raise KinematicsError(
        f'forward kinematics: sample {bad} did not converge in {max_iterations} iterations '
        f'(leg-length residual {worst[bad]:.3g} m > {tolerance:g} m)')

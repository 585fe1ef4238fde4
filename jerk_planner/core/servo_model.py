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
A simulated linear actuator per leg: a digital position servo driving a compliant drive.

Each leg is a two-mass system: the motor side (rotor inertia reflected through the screw,
mass ``motor_mass``) and the load side (the leg's share of the payload, ``load_mass``),
joined by the transmission's stiffness and damping. The transmission's resonance is why
jerk matters: a fast change of acceleration rings the load against the motor.

The controller runs once per servo period with a zero-order hold on its force:
F = (m_motor + m_load) a_ref + b v_ref + Kp (q_ref - x_motor) + Kd (v_ref - v_motor),
saturated at ``force_limit``; the motor speed saturates at ``velocity_limit``. The
plant is linear between control instants, so it is discretised exactly (matrix
exponential), which makes the simulated 1 kHz exact however the host's timer jitters.
The measured (actual) position is the load's.
"""

from dataclasses import dataclass, field, fields

import numpy as np
from scipy.linalg import expm

from .problem import ProblemError


def _parameter(default, description, bounds, adjustable=False):
    """Declare a field with its description, range and whether it may change while running."""
    return field(default=default, metadata={'description': description, 'range': bounds,
                                            'adjustable': adjustable})


@dataclass(frozen=True)
class ActuatorParameters:
    """
    Parameters of one simulated leg, SI units.

    Each field's metadata holds its description with its unit, its range, and whether it
    may change while the servo runs (the controller's gains and saturations; the plant's
    masses, stiffness, damping and friction are fixed once discretised).
    """

    motor_mass: float = _parameter(20.0, 'motor-side equivalent mass, kg', (1e-3, 1e5))
    load_mass: float = _parameter(30.0, 'load-side mass per leg, kg', (1e-3, 1e5))
    stiffness: float = _parameter(3.0e5, 'transmission stiffness, N/m', (1.0, 1e10))
    damping: float = _parameter(190.0, 'transmission damping, N s/m', (1e-6, 1e7))
    viscous_friction: float = _parameter(
        50.0, 'motor-side viscous friction b, N s/m (also the velocity feed-forward gain)',
        (1e-6, 1e7))
    position_gain: float = _parameter(2.0e5, 'position gain Kp, N/m', (1e-3, 1e10), True)
    velocity_gain: float = _parameter(4.4e3, 'velocity gain Kd, N s/m', (1e-3, 1e8), True)
    force_limit: float = _parameter(4000.0, 'motor force saturation, N', (1e-3, 1e7), True)
    velocity_limit: float = _parameter(0.5, 'motor speed saturation, m/s', (1e-4, 100.0),
                                       True)

    def __post_init__(self):
        for item in fields(self):
            value = getattr(self, item.name)
            low, high = item.metadata['range']
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    np.isfinite(value) and low <= value <= high):
                raise ProblemError(f'actuator.{item.name}: must be a number from {low:g} to '
                                   f'{high:g}, got {value!r}')

    @property
    def resonance_hz(self) -> float:
        """Natural frequency of the motor-load resonance, Hz."""
        reduced = self.motor_mass * self.load_mass / (self.motor_mass + self.load_mass)
        return float(np.sqrt(self.stiffness / reduced) / (2 * np.pi))


def _discretise(parameters: ActuatorParameters, period: float):
    """Exact zero-order-hold discretisation of the two-mass plant: (A_d, B_d)."""
    m1, m2 = parameters.motor_mass, parameters.load_mass
    k, c, b = parameters.stiffness, parameters.damping, parameters.viscous_friction
    # State [x_motor, v_motor, x_load, v_load]; input motor force.
    a = np.array([[0, 1, 0, 0],
                  [-k / m1, -(c + b) / m1, k / m1, c / m1],
                  [0, 0, 0, 1],
                  [k / m2, c / m2, -k / m2, -c / m2]])
    augmented = np.zeros((5, 5))
    augmented[:4, :4] = a
    augmented[1, 4] = 1 / m1
    exponential = expm(augmented * period)
    return exponential[:4, :4], exponential[:4, 4]


@dataclass(frozen=True)
class ServoStep:
    """One servo period for every leg: shape (legs,) each."""

    actual_position: np.ndarray
    actual_velocity: np.ndarray
    commanded_force: np.ndarray
    applied_force: np.ndarray


class ServoModel:
    """The legs' actuators, stepped one servo period at a time (vectorised over legs)."""

    def __init__(self, parameters: ActuatorParameters, period: float, initial_positions):
        if not (np.isfinite(period) and period > 0):
            raise ProblemError(f'servo_period: must be positive, got {period!r}')
        self.parameters = parameters
        self.period = period
        self._a, self._b = _discretise(parameters, period)
        positions = np.asarray(initial_positions, dtype=float)
        self.state = np.zeros((positions.size, 4))
        self.state[:, 0] = positions
        self.state[:, 2] = positions

    @property
    def positions(self) -> np.ndarray:
        """Load-side (measured) positions, m."""
        return self.state[:, 2].copy()

    @property
    def velocities(self) -> np.ndarray:
        return self.state[:, 3].copy()

    def feedforward_force(self, velocity, acceleration) -> np.ndarray:
        """(m_motor + m_load) a_ref + b v_ref, N."""
        p = self.parameters
        return (p.motor_mass + p.load_mass) * acceleration + p.viscous_friction * velocity

    def step(self, position, velocity, acceleration) -> ServoStep:
        """Advance one period tracking the commanded state; returns the state at its end."""
        p = self.parameters
        force = (self.feedforward_force(velocity, acceleration)
                 + p.position_gain * (position - self.state[:, 0])
                 + p.velocity_gain * (velocity - self.state[:, 1]))
        applied = np.clip(force, -p.force_limit, p.force_limit)
        self.state = self.state @ self._a.T + applied[:, None] * self._b[None, :]
        np.clip(self.state[:, 1], -p.velocity_limit, p.velocity_limit, out=self.state[:, 1])
        return ServoStep(self.positions, self.velocities, force, applied)

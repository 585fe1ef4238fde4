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
Kinematic limits as smooth constraint rows (paper Eq. 14, 16-19).

Every limit |x| <= L becomes the two rows 1 - x / L >= 0 and 1 + x / L >= 0, so each row is
dimensionless and smooth in h. Because the spline is cubic, these rows are exact, not
sampled:

- jerk is constant on each interval (Eq. 19);
- acceleration is linear on each interval, so its extremes are at the knots (Eq. 18);
- velocity is quadratic on each interval, so its extremes are at the knots or at the
  interior stationary point where the acceleration crosses zero (Eq. 16-17; the PDF lost
  the dots: t* solves A(t*) = 0 and the bound applies to the velocity there).

The prescribed end velocities and accelerations are checked when the problem is built, so
only the interior knots give rows.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .problem import LIMIT_NAMES, Limits
from .spline import KnotSpline, SplineSensitivity


@dataclass(frozen=True)
class Peaks:
    """Largest |velocity|, |acceleration| and |jerk| per joint, shape (3, N) each."""

    values: np.ndarray
    ratios: np.ndarray

    def worst(self):
        """(limit name, joint index, ratio) of the largest ratio to its limit."""
        kind, joint = np.unravel_index(int(np.argmax(self.ratios)), self.ratios.shape)
        return LIMIT_NAMES[kind], int(joint), float(self.ratios[kind, joint])


def _stationary_offsets(spline: KnotSpline):
    """Offset sigma in [0, h_i] of the velocity extremum on each interval, shape (n-1, N)."""
    jerk = spline.jerks
    sigma = np.divide(-spline.accelerations[:-1], jerk, out=np.zeros_like(jerk),
                      where=jerk != 0)
    np.maximum(sigma, 0.0, out=sigma)
    return np.minimum(sigma, spline.intervals[:, None], out=sigma)


def interior_velocity_extrema(spline: KnotSpline) -> np.ndarray:
    """
    Velocity at the stationary point of each interval (paper Eq. 16), shape (n-1, N).

    Where the acceleration keeps its sign on an interval, the stationary point is clipped to
    the interval's nearer end, so the value is continuous in h.
    """
    sigma = _stationary_offsets(spline)
    return (spline.velocities[:-1] + spline.accelerations[:-1] * sigma
            + spline.jerks * sigma**2 / 2)


def _interior_extrema_sensitivity(spline, sensitivity):
    """
    d/dh of :func:`interior_velocity_extrema`, shape (n-1, n-1, N).

    At an interior stationary point dv/dsigma = 0, so only the explicit dependence counts
    (envelope theorem); clipped at sigma = h_i the end moves with h_i at rate A_{i+1}.
    """
    sigma = _stationary_offsets(spline)
    h = spline.intervals
    derivative = (sensitivity.velocities[:-1] + sigma[:, None] * sensitivity.accelerations[:-1]
                  + sigma[:, None]**2 / 2 * sensitivity.jerks)
    at_end = (sigma == h[:, None]) & (spline.jerks != 0)
    index = np.arange(h.size)
    derivative[index, index] += np.where(at_end, spline.accelerations[1:], 0.0)
    return derivative


def _signed_quantities(spline):
    """List the limited quantities, each with its limit kind: list of (kind, values (k, N))."""
    return [(0, spline.velocities[1:-1]), (0, interior_velocity_extrema(spline)),
            (1, spline.accelerations[1:-1]), (2, spline.jerks)]


def _signed_sensitivities(spline, sensitivity):
    return [sensitivity.velocities[1:-1], _interior_extrema_sensitivity(spline, sensitivity),
            sensitivity.accelerations[1:-1], sensitivity.jerks]


def limit_ratios(spline: KnotSpline, limits: Limits) -> np.ndarray:
    """Every limited quantity divided by its limit, signed, flattened to shape (rows,)."""
    table = limits.as_rows()
    return np.concatenate([(values / table[kind]).ravel()
                           for kind, values in _signed_quantities(spline)])


def limit_ratio_jacobian(spline: KnotSpline, sensitivity: SplineSensitivity,
                         limits: Limits) -> np.ndarray:
    """d/dh of :func:`limit_ratios`, shape (rows, n-1)."""
    table = limits.as_rows()
    blocks = []
    for (kind, _), derivative in zip(_signed_quantities(spline),
                                     _signed_sensitivities(spline, sensitivity)):
        scaled = derivative / table[kind][None, None, :]
        blocks.append(np.moveaxis(scaled, 1, 2).reshape(-1, spline.intervals.size))
    return np.vstack(blocks)


def exact_peaks(spline: KnotSpline, limits: Limits) -> Peaks:
    """Peaks over the whole trajectory from the knots and interval extrema (Eq. 16-19)."""
    values = np.empty((3, spline.jerks.shape[1]))
    np.maximum(np.abs(spline.velocities).max(axis=0),
               np.abs(interior_velocity_extrema(spline)).max(axis=0), out=values[0])
    np.abs(spline.accelerations).max(axis=0, out=values[1])
    np.abs(spline.jerks).max(axis=0, out=values[2])
    return Peaks(values, values / limits.as_rows())

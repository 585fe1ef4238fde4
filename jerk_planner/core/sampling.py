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

"""Dense samples of a spline at the servo period, and the limits verified on them."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .constraints import Peaks
from .problem import Limits
from .spline import KnotSpline


@dataclass(frozen=True)
class Samples:
    """
    A trajectory sampled on a uniform grid.

    Attributes
    ----------
    times : ndarray, shape (k,)
        Sample times in s: 0, dt, 2 dt, ..., and T itself when T is not on the grid.
    positions, velocities, accelerations, jerks : ndarray, shape (k, N)

    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    jerks: np.ndarray


def sample_times(duration: float, period: float) -> np.ndarray:
    """0, dt, 2 dt, ... up to ``duration``, which is always the last sample."""
    count = int(np.floor(duration / period + 1e-9))
    times = np.arange(count + 1) * period
    if duration - times[-1] > 1e-9 * max(1.0, duration):
        times = np.append(times, duration)
    else:
        times[-1] = duration
    return times


def sample(spline: KnotSpline, period: float = 0.001) -> Samples:
    """
    Sample position, velocity, acceleration and jerk every ``period`` seconds.

    Each sample evaluates the cubic of its interval (paper Eq. 1, with Eq. 2-3 and 10 for
    its derivatives) about the interval's start knot; a sample on a knot takes the interval
    that starts there.
    """
    times = sample_times(spline.duration, period)
    index = np.minimum(np.searchsorted(spline.times, times, side='right') - 1,
                       spline.intervals.size - 1)
    joints = spline.positions.shape[1]
    # Same-shape arithmetic: broadcasting a (k, 1) column costs 4x an elementwise product.
    offsets = np.repeat(times - spline.times[index], joints).reshape(-1, joints)
    jerks, accelerations, velocities, positions = (
        np.take(values, index, axis=0) for values in (
            spline.jerks, spline.accelerations, spline.velocities, spline.positions))
    half = offsets * jerks / 2
    positions += offsets * (velocities + offsets * (accelerations / 2 + half / 3))
    velocities += offsets * (accelerations + half)
    accelerations += 2 * half
    return Samples(times, positions, velocities, accelerations, jerks)


def _largest_magnitudes(values: np.ndarray) -> np.ndarray:
    """
    Return the largest |value| of each column of a (k, N) array, by pairwise halving.

    numpy's reduction along the long axis of a narrow row-major array is 5x slower (200
    against 40 us for 9,101 x 6).
    """
    magnitudes = np.abs(values)
    while magnitudes.shape[0] > 1:
        half = magnitudes.shape[0] // 2
        folded = np.maximum(magnitudes[:half], magnitudes[half:2 * half])
        if magnitudes.shape[0] % 2:
            folded[0] = np.maximum(folded[0], magnitudes[-1])
        magnitudes = folded
    return magnitudes[0]


def sampled_peaks(samples: Samples, limits: Limits) -> Peaks:
    """Largest |velocity|, |acceleration|, |jerk| over the samples, and their ratios."""
    values = np.stack([_largest_magnitudes(x) for x in (
        samples.velocities, samples.accelerations, samples.jerks)])
    return Peaks(values, values / limits.as_rows())


def within_limits(peaks: Peaks) -> bool:
    """Check every peak against its limit, strictly: no slack for round-off."""
    return bool(np.all(peaks.ratios <= 1))

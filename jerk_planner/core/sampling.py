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


#: Samples evaluated per block: the block's temporaries stay in the cache, and a path of
#: millions of samples allocates little beyond its four result arrays.
BLOCK_SAMPLES = 1 << 13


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
    all_offsets = times - spline.times[index]
    joints = spline.positions.shape[1]
    results = [np.empty((times.size, joints)) for _ in range(4)]
    for first in range(0, times.size, BLOCK_SAMPLES):
        rows = slice(first, first + BLOCK_SAMPLES)
        block = index[rows]
        positions, velocities, accelerations, jerks = (result[rows] for result in results)
        for values, out in ((spline.positions, positions), (spline.velocities, velocities),
                            (spline.accelerations, accelerations), (spline.jerks, jerks)):
            np.take(values, block, axis=0, out=out)
        # Same-shape arithmetic: broadcasting a (k, 1) column costs 4x an elementwise product.
        offsets = np.repeat(all_offsets[rows], joints).reshape(-1, joints)
        half = offsets * jerks
        half *= 0.5
        work = half / 3
        work += accelerations / 2
        work *= offsets
        work += velocities
        work *= offsets
        positions += work
        np.add(accelerations, half, out=work)
        work *= offsets
        velocities += work
        half *= 2
        accelerations += half
    return Samples(times, *results)


def _largest_magnitudes(values: np.ndarray) -> np.ndarray:
    """
    Return the largest |value| of each column of a (k, N) array, by pairwise halving.

    numpy's reduction along the long axis of a narrow row-major array is 5x slower (200
    against 40 us for 9,101 x 6). The halving runs block by block: |values| of a whole
    long path would be a fresh array as large as the path (28 MB at K = 300), and its first
    touch cost more than the halving.
    """
    largest = np.zeros(values.shape[1])
    for first in range(0, values.shape[0], BLOCK_SAMPLES):
        magnitudes = np.abs(values[first:first + BLOCK_SAMPLES])
        while magnitudes.shape[0] > 1:
            half = magnitudes.shape[0] // 2
            folded = np.maximum(magnitudes[:half], magnitudes[half:2 * half])
            if magnitudes.shape[0] % 2:
                folded[0] = np.maximum(folded[0], magnitudes[-1])
            magnitudes = folded
        np.maximum(largest, magnitudes[0], out=largest)
    return largest


def sampled_peaks(samples: Samples, limits: Limits) -> Peaks:
    """Largest |velocity|, |acceleration|, |jerk| over the samples, and their ratios."""
    values = np.stack([_largest_magnitudes(x) for x in (
        samples.velocities, samples.accelerations, samples.jerks)])
    return Peaks(values, values / limits.as_rows())


def within_limits(peaks: Peaks) -> bool:
    """Check every peak against its limit, strictly: no slack for round-off."""
    return bool(np.all(peaks.ratios <= 1))

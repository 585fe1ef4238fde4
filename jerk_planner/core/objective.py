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

r"""
The jerk objective: sum over joints of the integral of squared jerk (paper Eq. 13, 15).

The jerk of a cubic spline is constant on each interval (paper Eq. 10, with the derivative
order the PDF lost restored: J_i = (A_{i+1} - A_i) / h_i), so the integral is exactly

.. math::
    \sum_j \int_0^T \dddot q_j^2 \, dt
    = \sum_j \sum_i \frac{(A_{j,i+1} - A_{j,i})^2}{h_i}

which is Eq. 15 with h_i in the denominator of each term.
"""
from __future__ import annotations

import numpy as np

from .spline import KnotSpline, SplineSensitivity


def jerk_integral(spline: KnotSpline) -> float:
    """Sum over joints of the integral of squared jerk (paper Eq. 15), units^2 / s^5."""
    return float(np.sum(np.diff(spline.accelerations, axis=0)**2 / spline.intervals[:, None]))


def jerk_integral_gradient(spline: KnotSpline, sensitivity: SplineSensitivity) -> np.ndarray:
    """d/dh of :func:`jerk_integral`, shape (n-1,)."""
    h = spline.intervals
    steps = np.diff(spline.accelerations, axis=0)
    d_steps = np.diff(sensitivity.accelerations, axis=0)
    through_accelerations = np.einsum('ij,ikj->k', 2 * steps / h[:, None], d_steps)
    explicit = -np.sum(steps**2, axis=1) / h**2
    return through_accelerations + explicit

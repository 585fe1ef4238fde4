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
Cubic spline with two virtual knots (paper Eq. 1-10; Lin, Chang and Luh 1983).

The spline passes through m real via points. Two virtual knots, the 2nd and the
second-last, have free positions, so that start and end velocity *and* acceleration can be
prescribed. With n = m + 2 knots, the unknowns are the n - 2 interior knot accelerations;
the virtual positions follow from them in closed form, and velocity continuity at the n - 2
interior knots gives a tridiagonal system (paper Eq. 4-8) whose matrix depends only on the
intervals h, so all joints are solved at once.

Indices are 0-based here: knots 0 .. n-1, interval i runs from knot i to knot i + 1 and has
length h[i]; knots 1 and n-2 are the virtual ones.

References
----------
.. [1] P. Wang, H. Yang, K. Xue, "Jerk-Optimal Trajectory Planning for Stewart Platform in
       Joint Space", ../shared/paper.txt.
.. [2] C.-S. Lin, P.-R. Chang, J. Y. S. Luh, "Formulation and optimization of cubic
       polynomial joint trajectories for industrial robots", IEEE TAC 28(12), 1983.

"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PPoly
from scipy.linalg.lapack import dgtsv


@dataclass(frozen=True)
class KnotSpline:
    """
    The solved spline at its knots, for all joints.

    Attributes
    ----------
    intervals : ndarray, shape (n-1,)
        h_i in s.
    positions : ndarray, shape (n, N)
        Knot positions q, the two virtual ones included.
    accelerations : ndarray, shape (n, N)
        Knot accelerations (the second derivatives of paper Eq. 1).
    times : ndarray, shape (n,)
        Knot times t_i in s, starting at 0 (derived).
    slopes : ndarray, shape (n-1, N)
        (q_{i+1} - q_i) / h_i (derived).
    jerks : ndarray, shape (n-1, N)
        Jerk on each interval, paper Eq. 10 with the lost dots restored:
        J_i = (A_{i+1} - A_i) / h_i (derived).
    velocities : ndarray, shape (n, N)
        Knot velocities from paper Eq. 2 at each interval start, and at the end (derived).

    """

    intervals: np.ndarray
    positions: np.ndarray
    accelerations: np.ndarray
    times: np.ndarray = field(init=False, repr=False)
    slopes: np.ndarray = field(init=False, repr=False)
    jerks: np.ndarray = field(init=False, repr=False)
    velocities: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        h = self.intervals[:, None]
        a = self.accelerations
        slopes = (self.positions[1:] - self.positions[:-1]) / h
        velocities = np.empty_like(self.positions)
        velocities[:-1] = slopes - h * (2 * a[:-1] + a[1:]) / 6
        velocities[-1] = slopes[-1] + h[-1] * (a[-2] + 2 * a[-1]) / 6
        times = np.empty(self.intervals.size + 1)
        times[0] = 0.0
        np.cumsum(self.intervals, out=times[1:])
        object.__setattr__(self, 'times', times)
        object.__setattr__(self, 'slopes', slopes)
        object.__setattr__(self, 'jerks', (a[1:] - a[:-1]) / h)
        object.__setattr__(self, 'velocities', velocities)

    @property
    def duration(self) -> float:
        """T in s: the last knot time (the end of the spline's domain)."""
        return float(self.times[-1])

    def ppoly(self) -> PPoly:
        """
        Return the spline as a ``scipy.interpolate.PPoly`` with coefficients of shape (4, n-1, N).

        ``s(t, nu)`` gives position (nu=0), velocity, acceleration and jerk (nu=3).
        """
        coefficients = np.stack([self.jerks / 6, self.accelerations[:-1] / 2,
                                 self.velocities[:-1], self.positions[:-1]])
        return PPoly(coefficients, self.times, extrapolate=False)


def _virtual_offsets(waypoints, h, boundary):
    """
    Virtual positions q_1 = c_s + beta_s A_1 and q_{n-2} = c_e + beta_e A_{n-2}.

    From the velocity conditions of paper Eq. 5 applied to Eq. 2 on the first and last
    interval. Returns (c_s, beta_s, c_e, beta_e); c_* have shape (N,).
    """
    h_s, h_e = h[0], h[-1]
    c_s = waypoints[0] + h_s * boundary.start_velocity + h_s**2 * boundary.start_acceleration / 3
    c_e = waypoints[-1] - h_e * boundary.end_velocity + h_e**2 * boundary.end_acceleration / 3
    return c_s, h_s**2 / 6, c_e, h_e**2 / 6


def _continuity_matrix(h):
    """
    Build the banded matrix of paper Eq. 6-8 after eliminating the virtual positions.

    Row r is velocity continuity at knot i = r + 1 (paper Eq. 4, multiplied through by
    h_{i-1} + h_i), column r is the unknown acceleration A_{r+1}. Returned in the
    ``scipy.linalg.solve_banded((1, 1), ...)`` layout, shape (3, n-2).
    """
    m = h.size - 1
    h_prev, h_next = h[:-1], h[1:]
    banded = np.zeros((3, m))
    banded[1] = 2 * (h_prev + h_next)
    banded[0, 1:] = h_next[:-1]
    banded[2, :-1] = h_prev[1:]
    # q_1 = c_s + beta_s A_1 enters rows 0 and 1 through the divided differences.
    beta_s, beta_e = h[0]**2 / 6, h[-1]**2 / 6
    _add(banded, 0, 0, 6 * (1 / h[0] + 1 / h[1]) * beta_s)
    _add(banded, 1, 0, -6 / h[1] * beta_s)
    # q_{n-2} = c_e + beta_e A_{n-2} enters the last two rows (m >= 2 always).
    _add(banded, m - 1, m - 1, 6 * (1 / h[-1] + 1 / h[-2]) * beta_e)
    _add(banded, m - 2, m - 1, -6 / h[-2] * beta_e)
    return banded


def _solve_tridiagonal(banded, rhs):
    """Solve the system of :func:`_continuity_matrix` for right-hand sides of shape (n-2, k)."""
    _, _, _, solution, info = dgtsv(banded[2, :-1], banded[1], banded[0, 1:], rhs)
    if info != 0:
        raise np.linalg.LinAlgError(f'continuity system is singular (LAPACK info {info})')
    return solution


def _add(banded, row, column, value):
    banded[1 + row - column, column] += value


def _divided_difference_matrix(h):
    """G with RHS = G q (paper Eq. 7, times h_{i-1} + h_i): shape (n-2, n), dense rows of 3."""
    m = h.size - 1
    rows = np.arange(m)
    G = np.zeros((m, m + 2))
    G[rows, rows] = 6 / h[:-1]
    G[rows, rows + 1] = -6 / h[:-1] - 6 / h[1:]
    G[rows, rows + 2] = 6 / h[1:]
    return G


def _with_virtual_knots(waypoints, first, last):
    """Return the knots: the via points with ``first`` and ``last`` virtual ones, (m+2, N)."""
    knots = np.empty((waypoints.shape[0] + 2, waypoints.shape[1]))
    knots[0], knots[1], knots[2:-2], knots[-2], knots[-1] = (
        waypoints[0], first, waypoints[1:-1], last, waypoints[-1])
    return knots


def _known_rhs(known, h, boundary):
    """
    Right-hand side G q of the knots' known parts (:func:`_divided_difference_matrix`).

    ``known`` holds the knots with the virtual positions' known parts c_s, c_e; the end
    accelerations' terms are moved over too.
    """
    rhs = _divided_difference_matrix(h) @ known
    rhs[0] -= h[0] * boundary.start_acceleration
    rhs[-1] -= h[-1] * boundary.end_acceleration
    return rhs


def solve_spline(waypoints, intervals, boundary) -> KnotSpline:
    """
    Solve the virtual-knot spline for all joints (paper Eq. 4-8).

    Parameters
    ----------
    waypoints : ndarray, shape (m, N)
        Real via points, m >= 2.
    intervals : ndarray, shape (m+1,)
        h_i in s, all positive.
    boundary : Boundary
        Start and end velocity and acceleration (paper Eq. 5).

    Returns
    -------
    KnotSpline

    """
    h = np.asarray(intervals, dtype=float)
    c_s, beta_s, c_e, beta_e = _virtual_offsets(waypoints, h, boundary)
    positions = _with_virtual_knots(waypoints, c_s, c_e)
    interior = _solve_tridiagonal(_continuity_matrix(h), _known_rhs(positions, h, boundary))
    accelerations = np.empty((h.size + 1, interior.shape[1]))
    accelerations[0], accelerations[1:-1], accelerations[-1] = (
        boundary.start_acceleration, interior, boundary.end_acceleration)
    positions[1] += beta_s * interior[0]
    positions[-2] += beta_e * interior[-1]
    return KnotSpline(h, positions, accelerations)


@dataclass(frozen=True)
class SplineSensitivity:
    """
    Derivatives of the knot positions and accelerations with respect to the intervals.

    Attributes
    ----------
    positions : ndarray, shape (n, n-1, N)
        d q_i / d h_k.
    accelerations : ndarray, shape (n, n-1, N)
        d A_i / d h_k.
    velocities : ndarray, shape (n, n-1, N)
        d v_i / d h_k for the knot velocities of :attr:`KnotSpline.velocities`.
    jerks : ndarray, shape (n-1, n-1, N)
        d J_i / d h_k for the interval jerks of :attr:`KnotSpline.jerks`.

    """

    positions: np.ndarray
    accelerations: np.ndarray
    velocities: np.ndarray
    jerks: np.ndarray


def spline_sensitivity(spline: KnotSpline, boundary) -> SplineSensitivity:
    """
    Exact d(q, A)/dh by implicit differentiation of the continuity system.

    With F(z, h) = 0 the continuity equations in the interior accelerations z,
    dz/dh = -M^{-1} dF/dh, where M is the banded matrix of :func:`_continuity_matrix`
    and dF/dh holds the explicit dependence on h at fixed z (including the virtual
    positions' own dependence on h_0 and h_{n-2}).
    """
    h = spline.intervals
    q, a = spline.positions, spline.accelerations
    n, N = q.shape
    m = n - 2
    s = spline.slopes
    rows = np.arange(m)
    knots = rows + 1
    dF = np.zeros((m, n - 1, N))
    # Explicit terms of h_{i-1} A_{i-1} + 2 (h_{i-1} + h_i) A_i + h_i A_{i+1} - 6 s_i + 6 s_{i-1}.
    dF[rows, knots - 1] += a[knots - 1] + 2 * a[knots] - 6 * s[knots - 1] / h[knots - 1, None]
    dF[rows, knots] += 2 * a[knots] + a[knots + 1] + 6 * s[knots] / h[knots, None]
    # The virtual positions depend on h_0 and h_{n-2} at fixed accelerations.
    G = _divided_difference_matrix(h)
    dq1_dh0 = (boundary.start_velocity + 2 * h[0] * boundary.start_acceleration / 3
               + h[0] * a[1] / 3)
    dq_last_dh = (-boundary.end_velocity + 2 * h[-1] * boundary.end_acceleration / 3
                  + h[-1] * a[-2] / 3)
    dF[:, 0] -= G[:, 1, None] * dq1_dh0
    dF[:, -1] -= G[:, n - 2, None] * dq_last_dh
    dz = -_solve_tridiagonal(_continuity_matrix(h), dF.reshape(m, -1)).reshape(m, n - 1, N)
    d_accelerations = np.zeros((n, n - 1, N))
    d_accelerations[1:-1] = dz
    d_positions = np.zeros((n, n - 1, N))
    d_positions[1] = h[0]**2 / 6 * dz[0]
    d_positions[1, 0] += dq1_dh0
    d_positions[-2] = h[-1]**2 / 6 * dz[-1]
    d_positions[-2, -1] += dq_last_dh
    return SplineSensitivity(d_positions, d_accelerations,
                             _velocity_sensitivity(spline, d_positions, d_accelerations),
                             _jerk_sensitivity(spline, d_accelerations))


def _unit_interval_terms(values, n):
    """Place per-interval values on the diagonal d/dh_i: shape (n-1, N) -> (n-1, n-1, N)."""
    out = np.zeros((n - 1, n - 1, values.shape[1]))
    index = np.arange(n - 1)
    out[index, index] = values
    return out


def _velocity_sensitivity(spline, dq, da):
    h = spline.intervals
    a = spline.accelerations
    n = h.size + 1
    hh = h[:, None, None]
    s = spline.slopes
    start = ((dq[1:] - dq[:-1]) / hh - hh * (2 * da[:-1] + da[1:]) / 6
             + _unit_interval_terms(-s / h[:, None] - (2 * a[:-1] + a[1:]) / 6, n))
    end = ((dq[-1] - dq[-2]) / h[-1] + h[-1] * (da[-2] + 2 * da[-1]) / 6)
    end[-1] += -s[-1] / h[-1] + (a[-2] + 2 * a[-1]) / 6
    return np.concatenate([start, end[None]])


def _jerk_sensitivity(spline, da):
    h = spline.intervals
    return ((da[1:] - da[:-1]) / h[:, None, None]
            + _unit_interval_terms(-spline.jerks / h[:, None], h.size + 1))

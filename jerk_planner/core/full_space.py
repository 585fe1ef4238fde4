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
The planning problem (paper Eq. 13-19) in full space, for a sparse interior-point solver.

The reduced formulation of :mod:`.planner` has only the intervals h as variables, and every
limit row depends on every h through the spline solve (paper Eq. 4-8): SLSQP's dense
subproblem then grows like K^3 in the number of via points. Here the knot states are
variables too: per joint the position q_i, velocity v_i and acceleration A_i at every knot
(the via points' positions and the end velocities and accelerations fixed by equal bounds;
the virtual positions, paper Eq. 5, and the interior states free). The spline is then the
pair of local equations of each interval (paper Eq. 2-3 integrated over h_i),

    q_{i+1} = q_i + v_i h_i + h_i^2 (2 A_i + A_{i+1}) / 6,
    v_{i+1} = v_i + h_i (A_i + A_{i+1}) / 2,

and every limit is local as well: the acceleration bound (Eq. 18) and the velocity bound at
the knots (Eq. 16) are bounds on variables, the jerk bound (Eq. 19) is the ratio
(A_{i+1} - A_i) / (JC h_i) within +-1 (its linear form, |A_{i+1} - A_i| <= JC h_i, made
IPOPT's minimum-time solves worse), and the interior velocity extremum (Eq. 17) depends on
one interval. So are the objective terms (A_{i+1} - A_i)^2 / h_i (Eq. 15). The knot times
t_i are variables as well, with t_{i+1} = t_i + h_i among the equations, so that the total
time T = t_K is a bound on one variable rather than a row in every h_i: with that dense row
each evaluation of the constraint Jacobian took 10 ms at K = 300, without it 3.7 ms. Every
Jacobian and Hessian is banded, and IPOPT (shipped in the casadi wheel, with MUMPS) solves
the problem in a time that grows about linearly with K.

It is the same problem as the reduced one: for given h the equations have exactly the
spline of :func:`.spline.solve_spline` as their solution. The planner solves the spline
again from the returned h and verifies it like any other.
"""
from __future__ import annotations

from dataclasses import dataclass
import functools
import importlib.util
import time

import numpy as np

from .objective import jerk_integral
from .problem import Problem
from .spline import KnotSpline

#: Up to this many intervals the solver is expanded into scalar expressions (casadi SX):
#: an iteration is then 2-4x faster and the one-off build 1.5-2x slower (K = 60: 28 against
#: 70 ms per solve, 250 against 125 ms to build); beyond it the build would dominate
#: (3.4 s at K = 1000).
EXPAND_MAX_INTERVALS = 64
#: IPOPT's status when it stopped at its acceptable tolerance, not its tolerance.
ACCEPTABLE = 'Solved_To_Acceptable_Level'
#: IPOPT's status when its deadline stopped it.
STOPPED = 'User_Requested_Stop'
#: IPOPT's status when it found the constraints locally infeasible (not a proof).
INFEASIBLE = 'Infeasible_Problem_Detected'


@functools.lru_cache(maxsize=1)
def available() -> bool:
    """Whether casadi (and with it IPOPT) is installed."""
    return importlib.util.find_spec('casadi') is not None


@dataclass(frozen=True)
class NlpResult:
    """A casadi solver's outcome: the intervals (s), whether it converged, iterations, status."""

    intervals: np.ndarray
    converged: bool
    iterations: int
    message: str


@functools.lru_cache(maxsize=8)
def _interval_function(joint_count: int):
    """
    Equations, objective term and limit ratios of one interval, as a casadi function.

    Inputs: h (s), the scaled states (q, v, A) at both knots, their scales and the limits.
    """
    import casadi as ca
    n = joint_count
    h = ca.SX.sym('h')
    start, end = ca.SX.sym('start', 3 * n), ca.SX.sym('end', 3 * n)
    scale = ca.SX.sym('scale', 3 * n)
    velocity_limit, jerk_limit = ca.SX.sym('velocity_limit', n), ca.SX.sym('jerk_limit', n)
    q0, v0, a0 = (start[k * n:(k + 1) * n] * scale[k * n:(k + 1) * n] for k in range(3))
    q1, v1, a1 = (end[k * n:(k + 1) * n] * scale[k * n:(k + 1) * n] for k in range(3))
    step = a1 - a0
    equations = ca.vertcat(
        (q1 - q0 - v0 * h - h**2 * (2 * a0 + a1) / 6) / scale[:n],
        (v1 - v0 - h * (a0 + a1) / 2) / scale[n:2 * n])
    # Stationary point of the velocity (Eq. 17): A(t*) = 0, clipped to the interval.
    offset = ca.fmin(ca.fmax(ca.if_else(step != 0, -a0 * h / step, 0), 0), h)
    extremum = v0 + a0 * offset + step * offset**2 / (2 * h)
    ratios = ca.vertcat(step / (h * jerk_limit), extremum / velocity_limit)
    return ca.Function('interval', [h, start, end, scale, velocity_limit, jerk_limit],
                       [equations, ca.sumsqr(step) / h, ratios])


@functools.lru_cache(maxsize=32)
def _solver(interval_count: int, joint_count: int, max_iterations: int, tolerance: float):
    """
    Build the IPOPT solver for one problem size, once: its data come as parameters.

    Variables x: the intervals h (s), the scaled knot states (3N per knot, knot by knot)
    and the knot times scaled by the start's duration. Parameters p: the state scales (3N),
    the velocity and jerk limits (N each), the start's duration (s) and the weights of the
    jerk integral and of T in the objective. Returns the solver and its
    deadline callback, whose ``deadline`` attribute is set before each call.
    """
    import casadi as ca
    n = joint_count
    knots = interval_count + 1
    x = ca.MX.sym('x', interval_count + 3 * n * knots + knots)
    p = ca.MX.sym('p', 5 * n + 3)
    h = x[:interval_count].T
    states = ca.reshape(x[interval_count:-knots], 3 * n, knots)
    times = x[-knots:].T
    scale, velocity_limit, jerk_limit = p[:3 * n], p[3 * n:4 * n], p[4 * n:5 * n]
    mapped = _interval_function(n).map(interval_count, 'serial')
    equations, terms, ratios = mapped(h, states[:, :-1], states[:, 1:], scale,
                                      velocity_limit, jerk_limit)
    duration = times[-1] * p[-3]
    steps = (times[1:] - times[:-1] - h / p[-3]) * interval_count
    g = ca.vec(ca.vertcat(equations, ratios, steps))
    deadline = _deadline_callback(x.numel(), g.numel())
    options = {'print_time': False, 'expand': interval_count <= EXPAND_MAX_INTERVALS,
               'ipopt.print_level': 0, 'ipopt.sb': 'yes',
               'ipopt.max_iter': max_iterations, 'ipopt.tol': tolerance,
               'iteration_callback': deadline}
    nlp = {'x': x, 'p': p, 'f': p[-2] * ca.sum2(terms) + p[-1] * duration, 'g': g}
    return ca.nlpsol('jerk_full_space', 'ipopt', nlp, options), deadline


def prepare(interval_count: int, joint_count: int, max_iterations: int = 3000,
            tolerance: float = 1e-10):
    """Build the solver of one size now, for the first :func:`solve_full_space` of it."""
    _solver(interval_count, joint_count, max_iterations, tolerance)


def forget_solvers():
    """Drop every cached solver, so that the next solve of each size builds its own."""
    _solver.cache_clear()


def _deadline_callback(variable_count: int, row_count: int):
    """Return an IPOPT iteration callback that stops the solve past its ``deadline``."""
    import casadi as ca

    class Deadline(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.deadline = None
            self.construct('deadline', {})

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, index):
            return ca.nlpsol_out(index)

        def get_name_out(self, index):
            return 'stop'

        def get_sparsity_in(self, index):
            name = ca.nlpsol_out(index)
            if name == 'f':
                return ca.Sparsity.scalar()
            if name in ('x', 'lam_x'):
                return ca.Sparsity.dense(variable_count)
            if name in ('g', 'lam_g'):
                return ca.Sparsity.dense(row_count)
            return ca.Sparsity(0, 0)

        def eval(self, arguments):  # noqa: A003 (casadi.Callback calls it by this name)
            return [int(self.deadline is not None and time.perf_counter() > self.deadline)]

    return Deadline()


def _state_scales(problem: Problem, duration: float):
    """Per-joint scales of q, v, A: VC T/K, VC and WC (units, units/s, units/s^2)."""
    limits = problem.limits
    step = duration / problem.interval_count
    return np.concatenate([limits.velocity * step, limits.velocity, limits.acceleration])


def _state_bounds(problem: Problem, spline_margin: float):
    """
    Lower and upper bounds of the knot states, shape (3N, n) each, unscaled.

    Real via points and the end velocities and accelerations are fixed; interior
    accelerations and velocities are bounded by their limits (Eq. 16, 18) shrunk by the
    margin; the virtual positions are free.
    """
    waypoints, boundary, limits = problem.waypoints, problem.boundary, problem.limits
    n, knots = problem.joint_count, problem.knot_count
    lower = np.empty((3 * n, knots))
    upper = np.empty((3 * n, knots))
    positions = np.vstack([waypoints[:1], np.full(n, np.nan), waypoints[1:-1],
                           np.full(n, np.nan), waypoints[-1:]]).T
    free = np.isnan(positions)
    lower[:n] = np.where(free, -np.inf, positions)
    upper[:n] = np.where(free, np.inf, positions)
    shrink = 1 - spline_margin
    for row, limit, start, end in ((1, limits.velocity, boundary.start_velocity,
                                    boundary.end_velocity),
                                   (2, limits.acceleration, boundary.start_acceleration,
                                    boundary.end_acceleration)):
        block = slice(row * n, (row + 1) * n)
        lower[block] = -shrink * limit[:, None]
        upper[block] = shrink * limit[:, None]
        lower[block, 0] = upper[block, 0] = start
        lower[block, -1] = upper[block, -1] = end
    return lower, upper


def solve_full_space(problem: Problem, start: KnotSpline, margin: float,
                     jerk_weight: float = 1.0, time_weight: float = 0.0,
                     max_iterations: int = 3000, tolerance: float = 1e-10,
                     deadline: float | None = None) -> NlpResult:
    """
    Minimise k_J * jerk integral + k_T * T subject to the limits (paper Eq. 13-19).

    With ``time_weight`` 0 (``fixed_time``), T is the start's duration; otherwise T is free:
    ``jerk_weight`` 0 gives the minimum time, both the ``time_jerk`` trade-off.

    Parameters
    ----------
    problem : Problem
        A problem without anchoring.
    start : KnotSpline
        The starting point (any intervals, their spline; it need not meet the limits).
    margin : float
        Every limit is aimed at (1 - margin) of itself, as in the reduced solver.
    jerk_weight, time_weight : float
        k_J (per units^2 / s^5) and k_T (per s); the objective is divided by its value at
        the start.
    max_iterations, tolerance : int, float
        IPOPT's ``max_iter`` and ``tol``.
    deadline : float or None
        ``time.perf_counter()`` reading after which IPOPT stops at its current iterate
        (``User_Requested_Stop``); a start already past it is returned at once.

    """
    duration = start.duration
    n, count = problem.joint_count, problem.interval_count
    scale = _state_scales(problem, duration)
    states = np.vstack([start.positions.T, start.velocities.T, start.accelerations.T])
    lower, upper = _state_bounds(problem, margin)
    states = np.clip(states, lower, upper)
    reference = max(jerk_weight * jerk_integral(start) + time_weight * duration, 1e-300)
    parameters = np.concatenate([scale, problem.limits.velocity, problem.limits.jerk,
                                 [duration, jerk_weight / reference, time_weight / reference]])
    if deadline is not None and time.perf_counter() >= deadline:
        return NlpResult(start.intervals, False, 0, 'stopped at the deadline')
    solver, stop = _solver(count, n, max_iterations, tolerance)
    stop.deadline = deadline
    scaled = scale[:, None]
    shrink = 1 - margin
    # Per interval: the spline equations, the jerk and velocity ratios, the time step.
    rows = np.tile(np.concatenate([np.zeros(2 * n), np.full(2 * n, shrink), [0.0]]), count)
    times = np.concatenate([[0.0], np.cumsum(start.intervals)]) / duration
    end_time = [1.0, 1.0] if time_weight == 0 else [0.0, np.inf]
    arguments = {
        'x0': np.concatenate([start.intervals, (states / scaled).ravel(order='F'), times]),
        'p': parameters,
        'lbx': np.concatenate([np.full(count, problem.min_interval),
                               (lower / scaled).ravel(order='F'),
                               [0.0], np.full(count - 1, -np.inf), end_time[:1]]),
        'ubx': np.concatenate([np.full(count, np.inf), (upper / scaled).ravel(order='F'),
                               [0.0], np.full(count - 1, np.inf), end_time[1:]]),
        'lbg': -rows,
        'ubg': rows,
    }
    result = solver(**arguments)
    stats = solver.stats()
    intervals = np.asarray(result['x'][:count]).ravel()
    return NlpResult(intervals, bool(stats['success']), int(stats['iter_count']),
                     str(stats['return_status']))

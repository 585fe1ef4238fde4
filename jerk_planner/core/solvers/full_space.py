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

import numpy as np

from ..problem import Problem
from ..spline import KnotSpline

#: Up to this many intervals the solver's functions are expanded into scalar expressions
#: (casadi SX), whose calls cost less than the MX ones of the mapped intervals.
EXPAND_MAX_INTERVALS = 16
#: IPOPT's options beyond its defaults. ``expect_infeasible_problem`` calls the
#: restoration phase sooner and leaves it only with a larger reduction of the constraint
#: violation: a part of a long path that cannot take its junction states in its nominal
#: time (:mod:`.parts`, merged then) is found so in fewer iterations. On 40 consecutive
#: 100-pose requests at T = 4 s taking over 50 or 150 ms into the previous plan, in
#: process: IPOPT's iterations 4267 and 4410 rather than 6464 and 6447, p90 124 and 144
#: rather than 214 and 227 ms, the same plans. On the recorded node requests (minimum time,
#: and fixed T at 1.02 x the minimum) 4468 and 5563 iterations rather than 4498 and 5668,
#: the same T and objectives; random paths of 30-300 via points take the same iterations.
IPOPT_OPTIONS = {'ipopt.expect_infeasible_problem': 'yes'}
#: IPOPT's status when it stopped at its acceptable tolerance, not its tolerance.
ACCEPTABLE = 'Solved_To_Acceptable_Level'
#: IPOPT's status when its deadline stopped it.
STOPPED = 'User_Requested_Stop'
#: IPOPT's status when it ran out of iterations; a solve's own cap reports it too.
OUT_OF_ITERATIONS = 'Maximum_Iterations_Exceeded'
#: IPOPT's own ``max_iter``, above every cap a solve sets: the cap is the iteration
#: callback's (:func:`_deadline_callback`), so that one solver of a size serves every cap.
IPOPT_MAX_ITERATIONS = 1_000_000
#: IPOPT's status when it found the constraints locally infeasible (not a proof).
INFEASIBLE = 'Infeasible_Problem_Detected'


@functools.cache
def available() -> bool:
    """Whether casadi (and with it IPOPT) is installed (asked once: every solve asks)."""
    return importlib.util.find_spec('casadi') is not None


@dataclass(frozen=True)
class NlpResult:
    """
    A casadi solver's outcome: the intervals (s), whether it converged, iterations, status.

    ``solver`` names the formulation (``'full_space'`` or ``'dense_sqp'``).
    """

    intervals: np.ndarray
    converged: bool
    iterations: int
    message: str
    solver: str = 'full_space'


def velocity_extremum(velocity, acceleration, step, h):
    """
    Return the velocity at the interval's stationary point (paper Eq. 17), symbolic.

    ``velocity`` and ``acceleration`` at the interval's start, ``step`` its change of
    acceleration over the interval of length ``h`` (casadi expressions, elementwise): the
    point where A(t*) = 0, clipped to the interval.
    """
    import casadi as ca
    offset = ca.fmin(ca.fmax(ca.if_else(step != 0, -acceleration * h / step, 0), 0), h)
    return velocity + acceleration * offset + step * offset**2 / (2 * h)


@functools.lru_cache(maxsize=8)
def _interval_functions(joint_count: int):
    """
    One interval's rows and objective term, and their derivatives, as casadi SX functions.

    The interval's variables are z = (h, scaled states at its start, at its end), 1 + 6N;
    its data are the state scales (3N) and the velocity and jerk limits (N each). Its rows
    are the two spline equations and the jerk and velocity ratios of every joint (4N), and
    its objective term is (A_{i+1} - A_i)^2 / h summed over joints (Eq. 15). Returns the
    functions ``value(z, data) -> (rows, term)``, ``gradient(z, data) -> d term / dz``,
    ``jacobian(z, data) ->`` the nonzeros of d rows / dz and ``hessian(z, data, sigma,
    multipliers) ->`` the nonzeros of the upper triangle of the Hessian of
    sigma term + multipliers . rows, and the sparsity of the last two.
    """
    import casadi as ca
    n = joint_count
    z = ca.SX.sym('z', 1 + 6 * n)
    h, start, end = z[0], z[1:1 + 3 * n], z[1 + 3 * n:]
    scale = ca.SX.sym('scale', 3 * n)
    velocity_limit, jerk_limit = ca.SX.sym('velocity_limit', n), ca.SX.sym('jerk_limit', n)
    q0, v0, a0 = (start[k * n:(k + 1) * n] * scale[k * n:(k + 1) * n] for k in range(3))
    q1, v1, a1 = (end[k * n:(k + 1) * n] * scale[k * n:(k + 1) * n] for k in range(3))
    step = a1 - a0
    extremum = velocity_extremum(v0, a0, step, h)
    rows = ca.vertcat((q1 - q0 - v0 * h - h**2 * (2 * a0 + a1) / 6) / scale[:n],
                      (v1 - v0 - h * (a0 + a1) / 2) / scale[n:2 * n],
                      step / (h * jerk_limit), extremum / velocity_limit)
    term = ca.sumsqr(step) / h
    sigma, multipliers = ca.SX.sym('sigma'), ca.SX.sym('multipliers', 4 * n)
    jacobian = ca.jacobian(rows, z)
    hessian = ca.triu(ca.hessian(sigma * term + ca.dot(multipliers, rows), z)[0])
    data = [z, scale, velocity_limit, jerk_limit]

    def nonzeros(matrix):
        return ca.vertcat(*(matrix.nz[k] for k in range(matrix.nnz())))

    return (ca.Function('interval', data, [rows, term]),
            ca.Function('interval_gradient', data, [ca.densify(ca.gradient(term, z))]),
            ca.Function('interval_jacobian', data, [nonzeros(jacobian)]),
            ca.Function('interval_hessian', data + [sigma, multipliers], [nonzeros(hessian)]),
            jacobian.sparsity(), hessian.sparsity())


def _assembled(rows, columns, shape, values):
    """
    Return the sparse matrix of ``values`` (a casadi column) added up at (rows, columns).

    Entries at the same place are summed: the knot shared by two intervals gets both of
    their Hessian blocks.
    """
    import casadi as ca
    places, entry = np.unique(np.asarray(columns) * shape[0] + rows, return_inverse=True)
    pattern = ca.Sparsity.triplet(*shape, (places % shape[0]).tolist(),
                                  (places // shape[0]).tolist())
    summing = ca.DM(ca.Sparsity.triplet(places.size, entry.size, entry.tolist(),
                                        list(range(entry.size))), 1.0)
    return ca.MX(pattern, ca.mtimes(summing, values))


@functools.lru_cache(maxsize=32)
def _solver(interval_count: int, joint_count: int, tolerance: float):
    """
    Build the IPOPT solver for one problem size, once: its data come as parameters.

    Variables x: the intervals h (s), the scaled knot states (3N per knot, knot by knot)
    and the knot times scaled by the start's duration. Parameters p: the state scales (3N),
    the velocity and jerk limits (N each), the start's duration (s) and the weights of the
    jerk integral and of T in the objective. Returns the solver and its iteration callback,
    whose deadline and iteration cap are set before each call (:func:`_deadline_callback`).
    A solver per iteration cap had made a solve with a cap that no prepared solver had
    (the minimum time's 100) build one inside it, 15-30 ms.

    The gradient, constraint Jacobian and Hessian of the Lagrangian are assembled from each
    interval's own (derived once, for one interval) rather than derived by casadi for the
    whole problem: at K = 300 the Jacobian takes 1.4 against 3.9 ms, the Hessian 1.6
    against 7.7 ms, and the build 0.03 against 0.14 s.
    """
    import casadi as ca
    n, count = joint_count, interval_count
    knots = count + 1
    variable_count = count + 3 * n * knots + knots
    rows_per_interval = 4 * n + 1
    row_count = count * rows_per_interval
    x = ca.MX.sym('x', variable_count)
    p = ca.MX.sym('p', 5 * n + 3)
    h = x[:count].T
    states = ca.reshape(x[count:-knots], 3 * n, knots)
    times = x[-knots:].T
    data = [p[:3 * n], p[3 * n:4 * n], p[4 * n:5 * n]]
    duration, jerk_weight, time_weight = p[-3], p[-2], p[-1]
    local = ca.vertcat(h, states[:, :-1], states[:, 1:])
    value = _interval_functions(n)[0]
    rows, terms = value.map(count, 'serial')(local, *data)
    g = ca.vec(ca.vertcat(rows, (times[1:] - times[:-1] - h / duration) * count))
    f = jerk_weight * ca.sum2(terms) + time_weight * duration * times[-1]
    derivatives = _derivatives(x, p, f, g, local, joint_count)
    expand = count <= EXPAND_MAX_INTERVALS
    if expand:
        derivatives = {name: function.expand() for name, function in derivatives.items()}
    deadline = _deadline_callback(variable_count, row_count)
    options = {'print_time': False, 'expand': expand, 'ipopt.print_level': 0,
               'ipopt.sb': 'yes', 'ipopt.max_iter': IPOPT_MAX_ITERATIONS,
               'ipopt.tol': tolerance,
               'iteration_callback': deadline, **IPOPT_OPTIONS, **derivatives}
    nlp = {'x': x, 'p': p, 'f': f, 'g': g}
    return ca.nlpsol('jerk_full_space', 'ipopt', nlp, options), deadline


def _derivatives(x, p, f, g, local, joint_count: int):
    """
    Return IPOPT's gradient, constraint Jacobian and Lagrangian Hessian, assembled.

    Each interval's own, from :func:`_interval_functions` mapped over the intervals
    (``local``: their variables, one column each), is added up at its place in the whole;
    the time-step rows are linear and their entries written directly. Returns the
    functions by their casadi nlpsol option names.
    """
    import casadi as ca
    n = joint_count
    count = local.size2()
    knots = count + 1
    variable_count, row_count = x.numel(), g.numel()
    rows_per_interval = 4 * n + 1
    data = [p[:3 * n], p[3 * n:4 * n], p[4 * n:5 * n]]
    duration, jerk_weight, time_weight = p[-3], p[-2], p[-1]
    _, gradient, jacobian, hessian, jacobian_pattern, hessian_pattern = (
        _interval_functions(n))
    interval = np.arange(count)
    columns = np.vstack([interval, count + 3 * n * interval + np.arange(3 * n)[:, None],
                         count + 3 * n * (interval + 1) + np.arange(3 * n)[:, None]])
    time_columns = count + 3 * n * knots + np.arange(knots)
    first_rows = interval * rows_per_interval

    gradient_f = _assembled(
        np.concatenate([columns.ravel(order='F'), time_columns[-1:]]),
        np.zeros(columns.size + 1, dtype=int), (variable_count, 1),
        ca.vertcat(jerk_weight * ca.vec(gradient.map(count, 'serial')(local, *data)),
                   time_weight * duration))

    local_rows = np.array(jacobian_pattern.row())
    local_columns = np.array(jacobian_pattern.get_col())
    step_rows = np.tile(first_rows + 4 * n, 3)
    step_columns = np.concatenate([interval, time_columns[:-1], time_columns[1:]])
    step_values = ca.vertcat(ca.repmat(-count / duration, count, 1),
                             np.full(count, -count), np.full(count, count))
    jacobian_g = _assembled(
        np.concatenate([(first_rows + local_rows[:, None]).ravel(order='F'), step_rows]),
        np.concatenate([columns[local_columns].ravel(order='F'), step_columns]),
        (row_count, variable_count),
        ca.vertcat(ca.vec(jacobian.map(count, 'serial')(local, *data)), step_values))

    objective_multiplier = ca.MX.sym('lam_f')
    multipliers = ca.MX.sym('lam_g', row_count)
    # The local variables are in increasing global order, so the local upper triangle
    # lands in the global one; the time rows are linear and add nothing.
    hessian_values = hessian.map(count, 'serial')(
        local, *data, ca.repmat(objective_multiplier * jerk_weight, 1, count),
        ca.reshape(multipliers, rows_per_interval, count)[:4 * n, :])
    hessian_lagrangian = _assembled(
        columns[np.array(hessian_pattern.row())].ravel(order='F'),
        columns[np.array(hessian_pattern.get_col())].ravel(order='F'),
        (variable_count, variable_count), ca.vec(hessian_values))

    return {
        'grad_f': ca.Function('nlp_grad_f', [x, p], [f, ca.densify(gradient_f)],
                              ['x', 'p'], ['f', 'grad_f_x']),
        'jac_g': ca.Function('nlp_jac_g', [x, p], [g, jacobian_g], ['x', 'p'],
                             ['g', 'jac_g_x']),
        'hess_lag': ca.Function('nlp_hess_l', [x, p, objective_multiplier, multipliers],
                                [hessian_lagrangian], ['x', 'p', 'lam_f', 'lam_g'],
                                ['triu_hess_gamma_x_x'])}


def prepare(interval_count: int, joint_count: int, tolerance: float = 1e-10):
    """Build the solver of one size now, for the first :func:`solve_full_space` of it."""
    _solver(interval_count, joint_count, tolerance)


def forget_solvers():
    """Drop every cached solver, so that the next solve of each size builds its own."""
    _solver.cache_clear()


def _deadline_callback(variable_count: int, row_count: int):
    """
    Return an IPOPT iteration callback that stops the solve once ``should_stop()``.

    It also ends the solve at ``max_iterations`` iterations as IPOPT's own ``max_iter`` does.
    IPOPT calls it at its start and after every iteration, before its convergence test, so
    it keeps the iterate of iteration ``max_iterations`` (``capped_iterate``) and stops at
    the next call: a solve that converges at its cap is converged. ``reached_cap`` tells
    whether the cap stopped it.
    """
    import casadi as ca

    class Deadline(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.should_stop = None
            self.max_iterations = IPOPT_MAX_ITERATIONS
            self.calls = 0
            self.reached_cap = False
            self.capped_iterate = None
            self.construct('deadline', {})

        def start(self, should_stop, max_iterations: int):
            self.should_stop, self.max_iterations = should_stop, max_iterations
            self.calls, self.reached_cap, self.capped_iterate = 0, False, None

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
            iteration, self.calls = self.calls, self.calls + 1
            if iteration == self.max_iterations:
                self.capped_iterate = np.asarray(arguments[0]).ravel()
            self.reached_cap = iteration > self.max_iterations
            return [int(self.reached_cap or (
                self.should_stop is not None and self.should_stop()))]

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
                     should_stop=None) -> NlpResult:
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
    should_stop : callable or None
        Called at every IPOPT iteration; once it returns True (a deadline passed, a newer
        request) IPOPT stops at its current iterate (``User_Requested_Stop``), and a solve
        asked to stop before it starts returns its start at once.

    """
    duration = start.duration
    n, count = problem.joint_count, problem.interval_count
    scale = _state_scales(problem, duration)
    states = np.vstack([start.positions.T, start.velocities.T, start.accelerations.T])
    lower, upper = _state_bounds(problem, margin)
    states = np.clip(states, lower, upper)
    # The objective is divided by its value at the (clipped) start, so that it starts at 1:
    # divided by the start spline's jerk integral instead, 1.3e8 for a 201-pose path whose
    # clipped start has 56, IPOPT stopped at its acceptable level 6x above the optimum.
    accelerations = states[2 * n:]
    start_jerk = np.sum(np.diff(accelerations, axis=1)**2 / start.intervals)
    reference = max(jerk_weight * start_jerk + time_weight * duration, 1e-300)
    parameters = np.concatenate([scale, problem.limits.velocity, problem.limits.jerk,
                                 [duration, jerk_weight / reference, time_weight / reference]])
    if should_stop is not None and should_stop():
        return NlpResult(start.intervals, False, 0, 'stopped at the deadline')
    solver, callback = _solver(count, n, tolerance)
    callback.start(should_stop, max_iterations)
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
    if callback.reached_cap:
        return NlpResult(callback.capped_iterate[:count], False, max_iterations,
                         OUT_OF_ITERATIONS)
    intervals = np.asarray(result['x'][:count]).ravel()
    return NlpResult(intervals, bool(stats['success']), int(stats['iter_count']),
                     str(stats['return_status']))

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
The reduced problem (paper Eq. 13-19 over the intervals h alone) with exact Hessians, by SQP.

For a few via points the reduced problem is small and dense: K intervals, about 4 N K limit
rows. Here the whole of it is one casadi expression: the continuity system of paper Eq. 4-8
is solved symbolically (the Thomas algorithm on its tridiagonal matrix, which is
diagonally dominant except next to a virtual knot when h_0 or h_{K-1} is several times its
neighbour; the planner solves the spline again with LAPACK and verifies it), so casadi
differentiates objective and limit rows twice, exactly. casadi's ``sqpmethod`` solves it
with the dense active-set QP solver DAQP. This is the paper's own method, SQP over h, with
an exact Hessian of the Lagrangian in place of a quasi-Newton one: on the paper's Case A it
converges in 6-7 iterations and 0.8 ms, where IPOPT in full space (:mod:`.full_space`)
takes 13 iterations and 4.4 ms, most of it IPOPT's own overhead per iteration.

The same solver minimises T (``time_weight``, the minimum time of paper Eq. 13 with T
free): on the node's own requests (test/data/node_requests) its optimum is a vertex, as many
active limit rows as intervals, and the SQP reaches it in 8-14 iterations (median, by its
start, :data:`.policy.MIN_TIME_DENSE_STARTS`) where IPOPT takes about 26.

The variables are the intervals divided by scales that come as parameters: ones (the
intervals themselves, the default), or the start's intervals (``scaled``), so that every
variable starts at 1 however short the first, virtual, interval is. Scaled, the SQP takes
more iterations from the usual starts (the recorded requests' median 23 rather than 16),
but from the last iterate of a failed unscaled run it converges where IPOPT was needed
(:func:`.planner.plan`).

The rows are the ones of :mod:`.constraints` and :mod:`.full_space`: velocity at the
interior knots (Eq. 16) and at each interval's stationary point (Eq. 17), acceleration at the
interior knots (Eq. 18) and the jerk of each interval (Eq. 19), each divided by its limit.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import functools
import logging
import sys

import numpy as np

from . import compiled, full_space
from .full_space import NlpResult, velocity_extremum
from ..objective import jerk_integral
from ..problem import Problem
from ..spline import KnotSpline

#: Above this many intervals the expressions (every row depends on every h) make each
#: iteration slower than IPOPT's in full space.
DENSE_MAX_INTERVALS = 16
#: Iteration cap: converged solves took 5-12 iterations on random problems and 23 (median)
#: on the node's 4-pose requests from a moving start at T = 4 s, whose optimum is 100x below
#: the start; at T near its minimum the SQP can stall, and IPOPT takes over sooner.
MAX_ITERATIONS = 40
#: How a plan names this formulation (:attr:`.planner.Plan.solver`).
SOLVER = 'dense_sqp'
#: casadi's status when the SQP step vanished before the dual tolerance was met.
STALLED = 'Search_Direction_Becomes_Too_Small'
#: The status of a solve that ended where a QP failed.
QP_FAILED = 'QP failed'
#: Backtracking steps of the line search (casadi's default, 3, took failed steps anyway and
#: solved 14 of those 40 node requests; 10 solves 38).
LINE_SEARCH_STEPS = 10


def _spline_expressions(h, waypoints, boundary):
    """
    Knot positions and accelerations of the virtual-knot spline (paper Eq. 4-8), symbolic.

    ``h`` is (K, 1), ``waypoints`` (K - 1, N), ``boundary`` the rows (1, N) of start and
    end velocity and acceleration. Follows :func:`.spline.solve_spline`.
    """
    import casadi as ca
    count = h.numel()
    start_velocity, start_acceleration, end_velocity, end_acceleration = boundary
    first, last = h[0], h[count - 1]
    c_s = waypoints[0, :] + first * start_velocity + first**2 * start_acceleration / 3
    c_e = waypoints[-1, :] - last * end_velocity + last**2 * end_acceleration / 3
    beta_s, beta_e = first**2 / 6, last**2 / 6
    known = ca.vertcat(waypoints[0, :], c_s, waypoints[1:-1, :], c_e, waypoints[-1, :])
    m = count - 1
    diagonal = [2 * (h[r] + h[r + 1]) for r in range(m)]
    upper = [h[r + 1] for r in range(m - 1)]
    lower = [h[r + 1] for r in range(m - 1)]
    diagonal[0] += 6 * (1 / first + 1 / h[1]) * beta_s
    diagonal[m - 1] += 6 * (1 / last + 1 / h[count - 2]) * beta_e
    if m > 1:
        lower[0] -= 6 / h[1] * beta_s
        upper[m - 2] -= 6 / h[count - 2] * beta_e
    rhs = [6 / h[r] * known[r, :] - (6 / h[r] + 6 / h[r + 1]) * known[r + 1, :]
           + 6 / h[r + 1] * known[r + 2, :] for r in range(m)]
    rhs[0] -= first * start_acceleration
    rhs[m - 1] -= last * end_acceleration
    ratios, reduced = [None] * m, [None] * m
    pivot = diagonal[0]
    reduced[0] = rhs[0] / pivot
    for r in range(1, m):
        ratios[r - 1] = upper[r - 1] / pivot
        pivot = diagonal[r] - lower[r - 1] * ratios[r - 1]
        reduced[r] = (rhs[r] - lower[r - 1] * reduced[r - 1]) / pivot
    interior = [None] * m
    interior[m - 1] = reduced[m - 1]
    for r in range(m - 2, -1, -1):
        interior[r] = reduced[r] - ratios[r] * interior[r + 1]
    accelerations = ca.vertcat(start_acceleration, *interior, end_acceleration)
    positions = ca.vertcat(waypoints[0, :], c_s + beta_s * interior[0], waypoints[1:-1, :],
                           c_e + beta_e * interior[-1], waypoints[-1, :])
    return positions, accelerations


#: With T free (``time_weight``) the SQP ends as stalled (:data:`STALLED`) where its step
#: (the largest change of a variable, s or the share of a scale) is below this, not
#: casadi's default of 1e-10: the minimum time crawls on at its vertex in steps of 1e-9 s
#: while its objective no longer changes. On 7 chains of 200 4-pose requests of the
#: latency bench's kind, the requests' SQP iterations 52934 rather than 60675, on 200
#: taking over late 6806 rather than 8249, on the recorded and early-takeover requests 2-7 %
#: fewer at their minimum T and at 1.02 x it; the same T on all 2400 and the same IPOPT
#: runs but one fewer on one chain. The jerk integral at the minimum T came out higher on 3
#: of the 1600 chain requests (1e-5, 0.15 % and 1.4 %: the polish starts from another
#: point of the same T). With 1e-6, 2 requests of one chain ended in the slower local
#: minimum (T 0.36 s rather than 0.18); at a fixed T, 1e-8 saved 0.3 % of the iterations
#: and raised the jerk integral of 5 requests by 1-2 %.
MIN_TIME_STEP_SIZE = 1e-7
#: The dual tolerance is this many times the primal one. The dual infeasibility (the
#: gradient of the Lagrangian, objective divided by its start value) stalls at 1-2e-10 by
#: round-off, and the line search then fails (``Search_Direction_Becomes_Too_Small``):
#: random K = 10 at 1.05-1.45 x its minimum T. With 10x, 84 of 85 random problems of 3-16
#: intervals converge rather than 82, all within 3.5e-9 of IPOPT's objective.
DUAL_TOLERANCE_FACTOR = 10


logger = logging.getLogger(__name__)
#: The solvers loaded from compiled libraries (:mod:`.compiled`), by size and options; None
#: where a library would not load.
_loaded = {}


def _solver(interval_count: int, joint_count: int, max_iterations: int, tolerance: float,
            free_time: bool = False, use_compiled: bool = True):
    """
    Return the SQP solver of one problem size: compiled once its library is in the cache.

    A library compiled by :func:`compile_solver` (in this process or another) is loaded at
    the first solve that finds it; until then, and with ``use_compiled`` False, the solver
    is the one casadi interprets (:data:`_interpreted`), with the same results.
    ``free_time``: the solver of problems with T free (:data:`MIN_TIME_STEP_SIZE`).
    """
    key = (interval_count, joint_count, max_iterations, tolerance, free_time)
    if use_compiled:
        solver = _loaded.get(key)
        if solver is None and key not in _loaded:
            path = _library(interval_count, joint_count)
            if path.exists():
                solver = _load(path, max_iterations, tolerance, free_time)
                if solver is not None:
                    solver = _settled(solver, interval_count, joint_count)
                _loaded[key] = solver
                compiled.mark_used(path)
        if solver is not None:
            return solver
    return _interpreted(*key)


@dataclass(frozen=True)
class BufferedSolver:
    """
    A casadi solver called through its buffers: its inputs and ``x`` are the arrays here.

    Through casadi's matrices a call converted its six inputs and its outputs, 0.33 ms of
    a solve (120 recorded-request solves of 6-8 intervals: 190 rather than 150 ms), with
    the same results to the last bit. The buffer's counters add up over its calls, so
    ``hessians`` keeps the count before the last one. Not for two threads at once.
    """

    solver: object
    buffer: object
    evaluate: Callable[[], None]
    inputs: dict
    x: np.ndarray
    hessians: list

    @classmethod
    def of(cls, solver):
        """Return ``solver`` with buffers and arrays of its own."""
        buffer, evaluate = solver.buffer()
        inputs = {name: np.zeros(solver.nnz_in(name))
                  for name in ('x0', 'p', 'lbx', 'ubx', 'lbg', 'ubg')}
        for name, values in inputs.items():
            buffer.set_arg(solver.index_in(name), memoryview(values))
        x = np.zeros(solver.nnz_out('x'))
        buffer.set_res(solver.index_out('x'), memoryview(x))
        return cls(solver, buffer, evaluate, inputs, x, [0])

    @property
    def row_count(self) -> int:
        """Return the number of rows g: the sum of the intervals, then the limit rows."""
        return self.inputs['lbg'].size

    def solve(self, **inputs) -> tuple[np.ndarray, dict, int]:
        """Return the solution x, the solve's stats and its Hessian evaluations."""
        for name, values in inputs.items():
            self.inputs[name][:] = values
        self.evaluate()
        stats = self.buffer.stats()
        hessians = stats['n_call_nlp_hess_l'] - self.hessians[0]
        self.hessians[0] = stats['n_call_nlp_hess_l']
        return self.x.copy(), stats, hessians


def _settled(solver, interval_count: int, joint_count: int) -> BufferedSolver:
    """
    Return ``solver`` buffered, after one trivial solve, so that its status is never unset.

    casadi's ``sqpmethod`` (3.8) leaves a solve's status as it was where a QP failed:
    unset on a solver's first solve (its stats then cannot be read, nor its iterations),
    the previous solve's on later ones, so that the same solve read ``QP failed`` with -1
    iterations or another solve's status with its own count. The trivial problem (every
    via point and boundary 0, unit limits and intervals) is at its optimum at the start.
    """
    count, n = interval_count, joint_count
    buffered = BufferedSolver.of(solver)
    rows = buffered.row_count - 1
    buffered.solve(x0=np.ones(count), lbx=np.zeros(count), ubx=np.full(count, np.inf),
                   p=np.concatenate([np.zeros((count - 1 + 4) * n), np.ones(3 * n),
                                     [1.0, 0.0], np.ones(count)]),
                   lbg=np.concatenate([[count], np.full(rows, -1.0)]),
                   ubg=np.concatenate([[count], np.full(rows, 1.0)]))
    return buffered


def _library(interval_count: int, joint_count: int):
    """Return where the compiled library of one size is cached (:mod:`.compiled`)."""
    sources = compiled.module_sources(sys.modules[__name__], full_space)
    return compiled.library_path(f'dense_sqp_{interval_count}x{joint_count}', sources,
                                 interval_count, joint_count)


def _load(path, max_iterations: int, tolerance: float, free_time: bool):
    """Return the solver whose functions are in the library at ``path``, or None."""
    import casadi as ca
    try:
        return ca.nlpsol(SOLVER, 'sqpmethod', str(path),
                         _options(max_iterations, tolerance, free_time))
    except RuntimeError as error:
        logger.warning('cannot load %s, the dense SQP stays interpreted: %s', path, error)
        return None


def _options(max_iterations: int, tolerance: float, free_time: bool = False) -> dict:
    """Return the options of casadi's ``sqpmethod``."""
    return {'qpsol': 'daqp', 'qpsol_options': {'error_on_fail': False},
            'convexify_strategy': 'eigen-clip', 'max_iter_ls': LINE_SEARCH_STEPS,
            'max_iter': max_iterations,
            'tol_pr': tolerance, 'tol_du': DUAL_TOLERANCE_FACTOR * tolerance,
            'error_on_fail': False,
            **({'min_step_size': MIN_TIME_STEP_SIZE} if free_time else {}),
            'print_header': False, 'print_iteration': False, 'print_status': False,
            'print_time': False,
            # A line-search trial step can make the spline NaN (casadi then shortens the
            # step); the answer is checked on its own, the warning is only noise.
            'show_eval_warnings': False}


def _build(interval_count: int, joint_count: int, max_iterations: int, tolerance: float):
    """
    Build the SQP solver for one problem size: the problem's data come as parameters.

    Parameters p: the via points (column-major), start and end velocity and acceleration,
    the velocity, acceleration and jerk limits (N each), the weights of the jerk integral
    and of T in the objective, and the scales of the intervals (s): the variables are the
    intervals divided by them (:func:`solve_dense`).
    """
    import casadi as ca
    count, n = interval_count, joint_count
    scale = ca.SX.sym('scale', count)
    x = ca.SX.sym('x', count)
    h = x * scale
    waypoints = ca.SX.sym('waypoints', count - 1, n)
    rows = [ca.SX.sym(name, 1, n) for name in (
        'start_velocity', 'start_acceleration', 'end_velocity', 'end_acceleration',
        'velocity_limit', 'acceleration_limit', 'jerk_limit')]
    jerk_weight, time_weight = ca.SX.sym('jerk_weight'), ca.SX.sym('time_weight')
    velocity_limit, acceleration_limit, jerk_limit = rows[4:]
    positions, accelerations = _spline_expressions(h, waypoints, rows[:4])
    durations = ca.repmat(h, 1, n)
    start = accelerations[:-1, :]
    step = accelerations[1:, :] - start
    velocities = ((positions[1:, :] - positions[:-1, :]) / durations
                  - durations * (2 * start + accelerations[1:, :]) / 6)
    extremum = velocity_extremum(velocities, start, step, durations)
    g = ca.vertcat(
        ca.sum1(h),
        ca.vec(velocities[1:, :] / ca.repmat(velocity_limit, count - 1, 1)),
        ca.vec(accelerations[1:-1, :] / ca.repmat(acceleration_limit, count - 1, 1)),
        ca.vec(step / durations / ca.repmat(jerk_limit, count, 1)),
        ca.vec(extremum / ca.repmat(velocity_limit, count, 1)))
    jerk = ca.sum1(ca.sum2(step**2) / h)
    p = ca.vertcat(ca.vec(waypoints), *(row.T for row in rows), jerk_weight, time_weight,
                   scale)
    nlp = {'x': x, 'p': p, 'f': jerk_weight * jerk + time_weight * ca.sum1(h), 'g': g}
    return ca.nlpsol(SOLVER, 'sqpmethod', nlp, _options(max_iterations, tolerance))


#: The solvers :func:`_build` made, by (intervals, joints): their functions are shared.
_built_solvers = {}


def _built(interval_count: int, joint_count: int):
    """Return the solver of one size as :func:`_build` makes it: its functions are shared."""
    key = (interval_count, joint_count)
    if key not in _built_solvers:
        _built_solvers[key] = _build(interval_count, joint_count, MAX_ITERATIONS, 1e-10)
    return _built_solvers[key]


@functools.lru_cache(maxsize=128)
def _interpreted(interval_count: int, joint_count: int, max_iterations: int,
                 tolerance: float, free_time: bool = False):
    """
    Return the interpreted solver of one size and options, built once.

    The expressions and their derivatives are built once a size (:func:`_built`: 55-65 ms
    for 4-7 intervals of 6 joints); the solvers of other options share them (9 ms each),
    with the same results to the last bit.
    """
    import casadi as ca
    built = _built(interval_count, joint_count)
    return _settled(ca.nlpsol(SOLVER, 'sqpmethod', built.oracle(), {
        **_options(max_iterations, tolerance, free_time),
        'hess_lag': built.get_function('nlp_hess_l'),
        'jac_fg': built.get_function('nlp_jac_fg')}), interval_count, joint_count)


def prepare(interval_count: int, joint_count: int, max_iterations: int = MAX_ITERATIONS,
            tolerance: float = 1e-10, use_compiled: bool = True):
    """Load (or, where no library loads, build) one size's solvers before their first solve."""
    for free_time in (False, True):
        _solver(interval_count, joint_count, max_iterations, tolerance, free_time, use_compiled)


def compile_solver(interval_count: int, joint_count: int, should_stop=None,
                   starting=None) -> str:
    """
    Compile the solver of one size into the cache unless it is there.

    Blocks for the compilation (2-13 s for 3-9 intervals of 6 joints, 53 s for 16); every
    later :func:`solve_dense` of the size, in any process, loads it. ``starting`` is called
    with the interval count before it compiles. The code is generated from a solver of its
    own, not the one solves of the size use (the node compiles on a thread of its own).
    Returns :func:`.compiled.compile_library`'s status.
    """
    path = _library(interval_count, joint_count)
    if path.exists():
        compiled.mark_used(path)
        return compiled.CACHED
    if starting is not None:
        starting(interval_count)
    return compiled.compile_library(
        _build(interval_count, joint_count, MAX_ITERATIONS, 1e-10), path, should_stop)


def _parameters(problem: Problem, jerk_weight: float, time_weight: float, scale):
    """Return the solver's parameters p (:func:`_build`) for ``problem``."""
    boundary, limits = problem.boundary, problem.limits
    return np.concatenate([
        problem.waypoints.ravel(order='F'), boundary.start_velocity,
        boundary.start_acceleration, boundary.end_velocity, boundary.end_acceleration,
        limits.velocity, limits.acceleration, limits.jerk, [jerk_weight, time_weight], scale])


@dataclass(frozen=True)
class LimitRows:
    """
    ``rows(h) -> (ratios, jacobian)``: the SQP's limit rows at intervals h (s), exactly.

    Evaluated through a casadi function buffer, which holds bare pointers to the arrays
    here (the intervals, the parameters and the outputs' nonzeros): they live as long as
    it does. Not for two threads at once.
    """

    buffer: object
    evaluate: Callable[[], None]
    intervals: np.ndarray
    parameters: np.ndarray
    outputs: tuple
    #: Shape, rows and columns of the nonzeros of g and of its Jacobian.
    places: tuple

    def __call__(self, h):
        self.intervals[:] = h
        self.evaluate()
        values, jacobian = (_dense(place, nonzeros) for place, nonzeros in zip(
            self.places, self.outputs[2:]))
        return values.ravel(), jacobian


def _dense(place, nonzeros):
    """Return the matrix of these nonzeros, without its first row (the sum of h)."""
    shape, row, column = place
    matrix = np.zeros(shape)
    matrix[row, column] = nonzeros
    return matrix[1:]


def limit_rows(problem: Problem, use_compiled: bool = True) -> LimitRows | None:
    """
    Return the SQP's limit rows of ``problem`` and their Jacobian, as a function of h (s).

    None until a solver of the problem's size has been loaded (``use_compiled``) or built:
    the rows never build one (55-65 ms, interpreted) for a plan whose SQP did not run.

    The rows of :func:`.constraints.limit_ratios` in another order, and their derivative
    by h, shape (rows, K), from the solver's own functions (the compiled ones where its
    library is cached), called through casadi's buffers rather than its matrices: 18 us
    for 6 intervals of 6 joints, against 170 us through matrices and 530 us for the
    spline, its sensitivity and the rows in numpy, which the vertex repair
    (:mod:`.vertex`) spent a quarter of a minimum-time plan on. The spline is the Thomas
    algorithm's, so the ratios differ from the LAPACK spline's in their last bits; plans
    are verified on the latter.
    """
    size = (problem.interval_count, problem.joint_count)
    loaded = next((buffered for key, buffered in _loaded.items()
                   if key[:2] == size and buffered is not None), None) if use_compiled else None
    solver = loaded.solver if loaded is not None else _built_solvers.get(size)
    if solver is None:
        return None
    function = solver.get_function('nlp_jac_fg')
    buffer, evaluate = function.buffer()
    intervals = np.zeros(problem.interval_count)
    parameters = _parameters(problem, 0.0, 1.0, np.ones(problem.interval_count))
    outputs = tuple(np.zeros(function.nnz_out(index)) for index in range(function.n_out()))
    buffer.set_arg(0, memoryview(intervals))
    buffer.set_arg(1, memoryview(parameters))
    for index, output in enumerate(outputs):
        buffer.set_res(index, memoryview(output))
    places = tuple((pattern.shape, np.array(pattern.row()), np.array(pattern.get_col()))
                   for pattern in map(function.sparsity_out, ('g', 'jac_g_x')))
    return LimitRows(buffer, evaluate, intervals, parameters, outputs, places)


def forget_solvers():
    """Drop every cached solver, so that the next solve of each size builds its own."""
    _interpreted.cache_clear()
    _built_solvers.clear()
    _loaded.clear()


def solve_dense(problem: Problem, start: KnotSpline, margin: float,
                max_iterations: int = MAX_ITERATIONS, tolerance: float = 1e-10,
                jerk_weight: float = 1.0, time_weight: float = 0.0,
                use_compiled: bool = True, scaled: bool = False) -> NlpResult:
    """
    Minimise k_J * jerk integral + k_T * T subject to the limits (paper Eq. 13-19) by SQP.

    With ``time_weight`` 0 T is the start's duration; otherwise T is free, and
    ``jerk_weight`` 0 gives the minimum time. Only casadi's success counts as converged:
    the step also vanishes (:data:`STALLED`) at a vertex with nearly parallel active rows
    (two legs with the same jerk bound: the multipliers are ill-determined and the dual
    tolerance is out of reach) as well as short of the optimum, and there the planner
    checks the point's stationarity (:func:`.vertex.stationarity`).

    Parameters
    ----------
    problem : Problem
        A problem without anchoring, with at most :data:`DENSE_MAX_INTERVALS` intervals.
    start : KnotSpline
        The starting point (its intervals sum to T at a fixed T); the objective is divided
        by its value there.
    margin, max_iterations, tolerance
        As for :func:`.full_space.solve_full_space`; the tolerance applies to the primal
        infeasibility, :data:`DUAL_TOLERANCE_FACTOR` times it to the dual one.
    jerk_weight, time_weight : float
        k_J (per units^2 / s^5) and k_T (per s), as for :func:`.full_space.solve_full_space`.
    use_compiled : bool
        Whether a compiled library of the size, if cached, is used (:func:`_solver`).
    scaled : bool
        Whether the variables are the intervals divided by the start's, all 1 at the start,
        rather than the intervals (s). Multiplied by 1, the unscaled variables give the
        same numbers to the last bit.

    """
    count = problem.interval_count
    duration = start.duration
    reference = max(jerk_weight * jerk_integral(start) + time_weight * duration, 1e-300)
    scale = start.intervals if scaled else np.ones(count)
    solver = _solver(count, problem.joint_count, max_iterations, tolerance, time_weight != 0,
                     use_compiled)
    shrink = 1 - margin
    total = [duration, duration] if time_weight == 0 else [0.0, np.inf]
    parameters = _parameters(problem, jerk_weight / reference, time_weight / reference, scale)
    rows = solver.row_count - 1
    x, stats, hessians = solver.solve(
        x0=start.intervals / scale, p=parameters, lbx=problem.min_interval / scale,
        ubx=np.inf, lbg=np.concatenate([total[:1], np.full(rows, -shrink)]),
        ubg=np.concatenate([total[1:], np.full(rows, shrink)]))
    intervals = x * scale
    iterations = int(stats['iter_count'])
    # A QP failed where the Hessian was evaluated for an iteration that never ended: the
    # status is then the previous solve's (:func:`_settled`).
    if hessians > iterations:
        return NlpResult(intervals, False, iterations, QP_FAILED, SOLVER)
    return NlpResult(intervals, bool(stats['success']), iterations,
                     str(stats['return_status']), SOLVER)

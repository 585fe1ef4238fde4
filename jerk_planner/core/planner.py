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
Jerk-optimal interval scheduling (paper Sec. II, Eq. 13-20) and its two variants.

``plan(problem)`` chooses the intervals h of the virtual-knot spline:

- ``fixed_time``: minimise the jerk integral (Eq. 15) subject to the velocity,
  acceleration and jerk limits (Eq. 16-19), sum h = T and h_i >= w (Eq. 14);
- ``min_time``: the smallest T for which every limit holds, on the servo grid (the next
  multiple of the servo period at which the limits hold);
- ``time_jerk``: minimise k_T T + k_J * jerk integral (Gasparetto and Zanotto 2008), its
  T likewise on the servo grid.

The paper's SQP-F is, with casadi installed, SQP with an exact Hessian over h for a few
via points (:mod:`.dense_sqp`) and IPOPT on the full-space formulation for more
(:mod:`.full_space`); otherwise, and as their fallback, scipy's SLSQP over h with exact
gradients (the reduced formulation, here). Which of them runs for which problem, and in
what order they fall back, is :mod:`.solvers.policy`'s table. A request whose limits cannot
all hold is a result, not an exception: it names the limit and joint that fail, the least
ratio of peak to limit found at the requested T, and the minimum feasible T. Every
returned plan is checked on dense samples at the servo period.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import enum
import functools
import logging
import time

import numpy as np

from .constraints import exact_peaks, limit_ratio_jacobian, limit_ratios, Peaks
from .objective import jerk_integral, jerk_integral_gradient
from .problem import LIMIT_NAMES, Mode, Problem, ProblemError
from .sampling import sample, sampled_peaks, Samples, within_limits
from .solvers import dense_sqp, full_space, vertex
from .solvers.policy import (FAST_BASIN_STRETCH, ITERATE_DRIFT, MIN_TIME_DENSE_ITERATIONS,
                             MIN_TIME_DENSE_STARTS, MIN_TIME_STARTS, MIN_TIME_UNCAPPED_STARTS,
                             minimum_time_first, minimum_time_iterations, SLOWER_BASIN,
                             SLOWER_BASIN_RATIO, solvers)
from .solvers.sqp import IntervalModel, minimize_sqp, Preempted, SolverOptions, SqpResult
from .spline import KnotSpline, solve_spline

logger = logging.getLogger(__name__)

#: A minimum time the dense SQP did not converge to (its iteration cap, or its step vanished
#: at a vertex) is kept, moved onto its active limit rows where it is beyond them, when its
#: KKT residual (relative to |grad T|) is at most this. On 200 4-pose node requests taking
#: over 30 ms into the previous plan (the latency bench's kind), from the half shape alone
#: (before :data:`.solvers.policy.MIN_TIME_DENSE_STARTS` had two), 122 of the SQP's 178
#: unconverged minimum times were kept, in about 8 ms where IPOPT takes about 60, every one
#: within 0.1 % of IPOPT's T; with 1e-2, one more, 0.38 % above it (residual 9.2e-3). On
#: the recorded requests the same 190 are answered by the dense SQP either way.
STATIONARITY_TOLERANCE = 5e-3
#: How a kept minimum time's solver message says so; a min_time plan's message repeats
#: that message then.
REPAIRED = 'kept on its active limit rows'
#: The solver aims this fraction inside every limit, so that SLSQP's round-off on active
#: rows never shows as a sample beyond the limit; verification is strict.
SOLVER_MARGIN = 1e-7
#: Up to this many intervals, IPOPT's verdict that a fixed T is locally infeasible is
#: checked by the reduced SLSQP (unless ``SolverOptions.fall_back`` is off). The verdict is local:
#: planning the paper's roll in parts of 4 gaps from the proportional shape (paper Eq. 20),
#: IPOPT gave up on 8 of 52 parts that SLSQP then solved (and the merged parts that followed
#: doubled the jerk integral, 2324 against 1327 m^2/s^5).
INFEASIBILITY_CHECK_MAX_INTERVALS = 40
#: A limit row joins SLSQP's subproblem once its signed ratio reaches this share of its bound.
ACTIVE_THRESHOLD = 0.5
#: Restarts of the reduced minimum time from its shortest feasible iterate, while SLSQP
#: stops unconverged and that iterate improves: from a moving start SLSQP's linearised
#: limits often become incompatible part-way (a 10-point problem stopped there at
#: T = 9.99 s with no limit active; restarted once, it converged at 7.22 s).
MIN_TIME_RESTARTS = 4
#: Servo periods beyond the first multiple tried for a free T to end on the servo grid.
GRID_STEPS = 3
#: A fixed-time start that meets every limit and whose jerk integral is at most this share
#: of the integral with every joint at its jerk limit for all of T (sum_j J_j^2 T) is the
#: plan: the optimum (>= 0) is within that of it, an RMS jerk of 1e-4 of the limit. A long
#: path's parts between smooth via points start there (:mod:`.parts`); on the planner
#: node's 100-pose requests, 10 in process, p50 186 rather than 313 ms at the 20 ms cycle
#: and 72 rather than 826 ms at T = 4 s, the same jerk integral to 4 digits.
NEGLIGIBLE_JERK = 1e-8


class PlanStatus(str, enum.Enum):
    OK = 'ok'
    INFEASIBLE = 'infeasible'
    NOT_CONVERGED = 'not_converged'


@dataclass(frozen=True)
class Plan:
    """
    A planned trajectory and how it was obtained.

    Attributes
    ----------
    status : PlanStatus
        ``OK`` only when every limit holds on the dense samples.
    spline : KnotSpline
        The spline at the chosen intervals (also for an infeasible request: the best found).
    objective : float
        Sum over joints of the integral of squared jerk (paper Eq. 15), units^2/s^5.
    peaks : Peaks
        Largest |v|, |a|, |j| per joint on ``samples`` (where they are None, the exact
        ones).
    samples : Samples or None
        The trajectory at the servo period, computed once when the plan was verified; None
        for a part of a long path that needed no solve (:func:`unsampled_start_plan`).
    iterations : int
        Solver iterations of every solve the plan ran (every phase, start and fallback;
        for a path in parts, summed over the parts).
    solve_time_s : float
        Wall time of :func:`plan`.
    message : str
        One human-readable line.
    virtual_knots : tuple of int
        Indices of the virtual knots in ``spline`` (2nd and second-last; more when the
        path was planned in parts).
    min_feasible_time : float or None
        The smallest T (s) at which the limits hold, where it was computed; for an
        infeasible anchored request, the T at which its least-peak plan, scaled in time,
        meets them.
    best_ratio : float or None
        For an infeasible fixed-time request: the least largest ratio of a peak to its limit
        found at the requested T (a local minimax; the start where that ends worse).
    solver : str
        What produced the intervals: ``'dense_sqp'``, ``'full_space'`` or ``'reduced'``
        (see :class:`.sqp.SolverOptions`), ``'start'`` when every solver's answer was
        unusable and the start intervals are returned, ``'negligible_jerk'`` when the start
        was the plan (:data:`NEGLIGIBLE_JERK`, converged), ``'evaluated'`` for
        :func:`evaluate`; several joined by ``+`` for a plan in parts.
    converged : bool
        Whether that solver reported convergence. A feasible plan that did not converge
        meets every limit but is not the optimum of its mode, and its message says so.

    """

    problem: Problem
    status: PlanStatus
    spline: KnotSpline
    objective: float
    peaks: Peaks
    samples: Samples | None
    iterations: int
    solve_time_s: float
    message: str
    min_feasible_time: float | None = None
    best_ratio: float | None = None
    virtual_knots: tuple = ()
    solver: str = ''
    converged: bool = False

    def __post_init__(self):
        if not self.virtual_knots:
            object.__setattr__(self, 'virtual_knots', (1, self.spline.intervals.size - 1))

    @property
    def feasible(self) -> bool:
        return self.status is PlanStatus.OK

    @property
    def intervals(self) -> np.ndarray:
        return self.spline.intervals

    @property
    def execution_time(self) -> float:
        return self.spline.duration

    @property
    def real_knot_times(self) -> np.ndarray:
        """Time of every real via point in s, shape (m,)."""
        return np.delete(self.spline.times, list(self.virtual_knots))

    @property
    def max_retiming(self) -> float | None:
        """
        Largest |t_k - nominal_k| over the via points in s, where they have nominal times.

        Knots after the last via point (a stop appended by the streaming planner) have
        none.
        """
        if self.problem.anchoring is None:
            return None
        nominal = self.problem.anchoring.nominal_times
        return float(np.max(np.abs(self.real_knot_times[:nominal.size] - nominal)))

    @functools.cached_property
    def peak_ratios(self) -> np.ndarray:
        """
        Largest |v|, |a|, |j| of the spline over its limits, shape (3,): what messages say.

        Exact between the samples, so at least the sampled ``peaks``, which verify it;
        computed once per plan.
        """
        return exact_peaks(self.spline, self.problem.limits).ratios.max(axis=1)

    @property
    def virtual_points(self) -> np.ndarray:
        """Positions of the virtual knots, shape (N, 2) (more columns for a plan in parts)."""
        return self.spline.positions[list(self.virtual_knots)].T

    def to_dict(self) -> dict:
        """Return the plan as plain JSON types (the ``--json`` output of the CLI)."""
        values = self.peaks.values
        result = {
            'feasible': self.feasible,
            'status': self.status.value,
            'mode': self.problem.mode.value,
            'joint_names': list(self.problem.joint_names),
            'intervals': self.intervals.tolist(),
            'knot_times': self.spline.times.tolist(),
            'execution_time': self.execution_time,
            'objective': self.objective,
            'max_abs_velocity': values[0].tolist(),
            'max_abs_acceleration': values[1].tolist(),
            'max_abs_jerk': values[2].tolist(),
            'peak_ratios': {'velocity': self.peaks.ratios[0].tolist(),
                            'acceleration': self.peaks.ratios[1].tolist(),
                            'jerk': self.peaks.ratios[2].tolist()},
            'virtual_points': self.virtual_points.tolist(),
            'iterations': self.iterations,
            'solver': self.solver,
            'converged': self.converged,
            'solve_time_s': self.solve_time_s,
            'message': self.message,
        }
        if self.problem.anchoring is not None:
            result['nominal_times'] = self.problem.anchoring.nominal_times.tolist()
            result['max_retiming'] = self.max_retiming
        if self.min_feasible_time is not None:
            result['min_feasible_time'] = self.min_feasible_time
        if self.best_ratio is not None:
            result['best_ratio'] = self.best_ratio
        return result


def proportional_intervals(problem: Problem, duration: float = 1.0) -> np.ndarray:
    """
    Intervals proportional to the slowest joint's travel time per gap (paper Eq. 20).

    The first and last real gaps each contain a virtual knot and are split in halves.
    Gaps without motion get a small share so that every interval stays positive.
    """
    travel = np.max(np.abs(np.diff(problem.waypoints, axis=0)) / problem.limits.velocity, axis=1)
    floor = 0.05 * travel.max() if travel.max() > 0 else 1.0
    travel = np.maximum(travel, floor)
    if travel.size == 1:
        shares = np.array([travel[0] / 3] * 3)
    else:
        shares = np.concatenate([[travel[0] / 2] * 2, travel[1:-1], [travel[-1] / 2] * 2])
    return duration * shares / shares.sum()


class _LimitRows:
    """
    The limit rows bound(y) - signed ratio >= 0, over an active subset of them.

    The variables are y = (h / scale, extra...). Every limit gives two signed rows,
    +ratio and -ratio (paper Eq. 16-19, see :mod:`.constraints`). SLSQP's subproblem is
    dense in the rows it is given, so it only gets the rows whose signed ratio has reached
    ``ACTIVE_THRESHOLD`` of its bound somewhere along the solve; all rows are checked after
    each solve (:func:`_solve_with_active_rows`).
    """

    def __init__(self, model: IntervalModel, scale: float, bound=None):
        self.model = model
        self.scale = scale
        self.limits = model.problem.limits
        self.intervals = model.problem.interval_count
        self.bound = bound or _unit_bound
        self.active = np.zeros(0, dtype=int)

    def _signed(self, y):
        ratios = limit_ratios(self.model.spline(y[:self.intervals] * self.scale), self.limits)
        ratios /= 1 - SOLVER_MARGIN
        return np.concatenate([ratios, -ratios])

    def _bounds(self, y, row_count):
        values, derivatives = self.bound(y, row_count)
        return np.concatenate([values, values]), np.vstack([derivatives, derivatives])

    def activate(self, y) -> bool:
        """Add the rows near activity at y; return whether any was added."""
        signed = self._signed(y)
        bounds, _ = self._bounds(y, signed.size // 2)
        near = np.flatnonzero(signed >= ACTIVE_THRESHOLD * bounds)
        merged = np.union1d(self.active, near)
        added = merged.size > self.active.size
        self.active = merged
        return added

    def violated(self, y) -> bool:
        """Whether any row, active or not, is violated at y."""
        signed = self._signed(y)
        return bool(np.any(signed > self._bounds(y, signed.size // 2)[0]))

    def values(self, y):
        signed = self._signed(y)
        bounds, _ = self._bounds(y, signed.size // 2)
        return bounds[self.active] - signed[self.active]

    def jacobian(self, y):
        spline, sensitivity = self.model.sensitivity(y[:self.intervals] * self.scale)
        d = limit_ratio_jacobian(spline, sensitivity, self.limits) * (
            self.scale / (1 - SOLVER_MARGIN))
        full = np.zeros((2 * d.shape[0], y.size))
        full[:d.shape[0], :self.intervals] = d
        full[d.shape[0]:, :self.intervals] = -d
        _, d_bounds = self._bounds(y, d.shape[0])
        return d_bounds[self.active] - full[self.active]

    def inequality(self):
        """Return the (values, jacobian) pair for SLSQP, or None while no row is active."""
        return (self.values, self.jacobian) if self.active.size else None


def _unit_bound(y, row_count):
    return np.ones(row_count), np.zeros((row_count, y.size))


def _solve_with_active_rows(rows: _LimitRows, solve, y0, options):
    """
    Run ``solve(y0, inequality)`` on the active rows until no row is violated.

    Each round adds the rows that came near activity at the last solution and restarts
    from it; the result's iteration count covers every round.
    """
    rows.activate(y0)
    iterations = 0
    for _ in range(options.activation_rounds):
        result = rows.model.counted(solve(y0, rows.inequality()))
        iterations += result.iterations
        if not rows.violated(result.x) or not rows.activate(result.x):
            break
        y0 = result.x
    return SqpResult(result.x, result.converged, iterations, result.message)


def _exactly_feasible(spline: KnotSpline, problem: Problem) -> bool:
    """Whether every limit holds exactly, and every anchored knot is within tolerance."""
    return within_limits(exact_peaks(spline, problem.limits)) and _anchoring_holds(
        problem, spline.intervals)


def _negligible_start(spline: KnotSpline, problem: Problem):
    """
    Return the jerk integral and exact peaks of an unanchored start that is the plan.

    None unless its jerk integral is negligible (:data:`NEGLIGIBLE_JERK`) and it meets
    every limit exactly.
    """
    if _is_anchored(problem):
        return None
    jerk = jerk_integral(spline)
    if jerk > NEGLIGIBLE_JERK * np.sum(problem.limits.jerk**2) * spline.duration:
        return None
    peaks = exact_peaks(spline, problem.limits)
    if not within_limits(peaks) or not _anchoring_holds(problem, spline.intervals):
        return None
    return jerk, peaks


def _is_anchored(problem):
    return problem.anchoring is not None and not problem.anchoring.is_free


def _knot_deviations(problem: Problem, intervals) -> np.ndarray:
    """t_k - nominal_k of the interior real knots, s."""
    return _knot_time_rows(problem) @ intervals - problem.anchoring.nominal_times[1:-1]


def _anchoring_holds(problem: Problem, intervals) -> bool:
    if problem.anchoring is None or problem.waypoints.shape[0] < 3:
        return True
    return bool(np.all(np.abs(_knot_deviations(problem, intervals))
                       <= problem.anchoring.tolerances[1:-1] + 1e-9))


def retiming(problem: Problem, intervals) -> float:
    """Largest |t_k - nominal_k| over the real knots in s; 0 without anchoring."""
    if problem.anchoring is None or problem.waypoints.shape[0] < 3:
        return 0.0
    return float(np.max(np.abs(_knot_deviations(problem, intervals))))


def _total_time_constraint(intervals, extra=0):
    """Return the constraint sum h / scale = 1 for variables (h / scale, extra...)."""
    row = np.concatenate([np.ones(intervals), np.zeros(extra)])[None, :]
    return (lambda y: np.array([y[:intervals].sum() - 1.0]), lambda y: row)


def _stacked(*pairs):
    """One (values, jacobian) pair from several, skipping None; None if all are."""
    pairs = [pair for pair in pairs if pair is not None]
    if len(pairs) <= 1:
        return pairs[0] if pairs else None
    return (lambda y: np.concatenate([pair[0](y) for pair in pairs]),
            lambda y: np.vstack([pair[1](y) for pair in pairs]))


def anchored_intervals(problem: Problem) -> np.ndarray:
    """Intervals that put every real knot at its anchoring's nominal time (issue #8)."""
    return nominal_intervals(problem.anchoring.nominal_times)


def nominal_intervals(times) -> np.ndarray:
    """
    Intervals (s) that put every real knot at its time in ``times`` (s, one per via point).

    The virtual knots split the first and last gaps in halves (thirds for a single gap).
    """
    gaps = np.diff(times)
    if gaps.size == 1:
        return np.full(3, gaps[0] / 3)
    return np.concatenate([[gaps[0] / 2] * 2, gaps[1:-1], [gaps[-1] / 2] * 2])


def _knot_time_rows(problem: Problem) -> np.ndarray:
    """Matrix C with (C h)_r the time of interior real via point r + 1 (knot r + 2)."""
    knots = np.arange(2, problem.waypoints.shape[0])
    return (np.arange(problem.interval_count)[None, :] < knots[:, None]).astype(float)


def _anchor_rows(problem: Problem, scale, extra=0):
    """
    Linear rows that keep the interior real knots near their nominal times (issue #8).

    For variables y = (h / scale, extra...): equality rows C y = nominal / scale when the
    tolerance is 0, otherwise two inequality rows tol / scale -+ (C y - nominal / scale)
    >= 0 per knot. Returns (inequality, equality), either None.
    """
    anchoring = problem.anchoring
    if anchoring is None or problem.waypoints.shape[0] < 3:
        return None, None
    matrix = np.hstack([_knot_time_rows(problem), np.zeros((problem.waypoints.shape[0] - 2,
                                                            extra))])
    nominal = anchoring.nominal_times[1:-1] / scale
    tolerance = anchoring.tolerances[1:-1] / scale
    exact, bounded = tolerance == 0, (tolerance > 0) & np.isfinite(tolerance)
    equality = inequality = None
    if np.any(exact):
        rows, target = matrix[exact], nominal[exact]
        equality = (lambda y: rows @ y - target, lambda y: rows)
    if np.any(bounded):
        both = np.vstack([-matrix[bounded], matrix[bounded]])
        offset = np.concatenate([tolerance[bounded] + nominal[bounded],
                                 tolerance[bounded] - nominal[bounded]])
        inequality = (lambda y: offset + both @ y, lambda y: both)
    return inequality, equality


def _retiming_penalty(problem: Problem, h):
    """Weight * sum of squared knot-time deviations and its gradient in h (issue #8)."""
    anchoring = problem.anchoring
    if anchoring is None or anchoring.weight == 0 or problem.waypoints.shape[0] < 3:
        return 0.0, np.zeros(h.size)
    matrix = _knot_time_rows(problem)
    deviation = matrix @ h - anchoring.nominal_times[1:-1]
    return (anchoring.weight * float(deviation @ deviation),
            2 * anchoring.weight * (matrix.T @ deviation))


def _solve_jerk_at_time(model, duration, h0, options):
    """
    Phase: minimise the jerk integral at fixed total time (paper Eq. 13-14).

    With anchoring, the knot-time rows join the total-time row, and the weighted retiming
    penalty joins the objective.
    """
    problem = model.problem
    scale = duration
    reference = max(jerk_integral(model.spline(h0)) + _retiming_penalty(problem, h0)[0],
                    1e-300)

    def objective(x):
        spline, sensitivity = model.sensitivity(x * scale)
        penalty, penalty_gradient = _retiming_penalty(problem, x * scale)
        return ((jerk_integral(spline) + penalty) / reference,
                (jerk_integral_gradient(spline, sensitivity) + penalty_gradient)
                * scale / reference)

    lower = np.full(h0.size, problem.min_interval / scale)
    anchor_inequality, anchor_equality = _anchor_rows(problem, scale)
    equality = _stacked(_total_time_constraint(h0.size), anchor_equality)
    return _solve_with_active_rows(
        _LimitRows(model, scale),
        lambda y0, rows: minimize_sqp(objective, y0, lower, _stacked(rows, anchor_inequality),
                                      equality, options),
        h0 / scale, options)


def _solve_in_casadi(model, h0, options, jerk_weight=1.0, time_weight=0.0):
    """
    Minimise k_J * jerk integral + k_T * T from intervals ``h0`` (s) with casadi's solvers.

    At a fixed T with few intervals the dense SQP (:mod:`.dense_sqp`) runs first; its
    answer is taken when it converged and meets every limit exactly (in 48 of 49 random
    fixed-time problems of 3-16 intervals, 3x faster than IPOPT, with the same objective to
    2e-15). Where it fails, it runs once more with its variables scaled by the start: at
    1.02 x their minimum T, on the recorded node requests IPOPT then ran 2 rather than 3
    times (p99 18 rather than 33 ms, in process), on the early takeovers 4 rather than 5,
    the same 198 and 200 at the reference's objective. Otherwise, and for a free T, IPOPT
    in full space runs. An answer IPOPT stops at
    its acceptable level may lie well above the optimum (the 201-pose roll at T = 4 s did,
    29.17 against 27.98 m^2/s^5, before its objective was scaled at the clipped start), so
    such an answer is solved once more from itself.

    Returns the result, or None when the reduced SLSQP should run instead: IPOPT ended
    neither converged nor out of time, nor locally infeasible at a fixed T beyond
    :data:`INFEASIBILITY_CHECK_MAX_INTERVALS` intervals, and the options fall back
    (``options.fall_back``; a part of a long path does not: it is merged instead).
    """
    problem = model.problem
    if time_weight == 0 and 'dense_sqp' in solvers(problem, options) and (
            not options.should_stop):
        for scaled in (False, True):
            if scaled and options.should_stop:
                break
            dense = model.counted(dense_sqp.solve_dense(
                problem, model.spline(h0), SOLVER_MARGIN,
                max_iterations=min(options.max_iterations, dense_sqp.MAX_ITERATIONS),
                use_compiled=options.compiled, scaled=scaled))
            feasible = dense.converged and _exactly_feasible(model.spline(dense.intervals),
                                                             problem)
            if feasible or not options.fall_back:
                return dense
        logger.info('dense SQP ended with %s; solving in full space', dense.message)

    def solve(intervals):
        return model.counted(full_space.solve_full_space(
            problem, model.spline(intervals), SOLVER_MARGIN, jerk_weight, time_weight,
            max_iterations=options.max_iterations,
            should_stop=lambda: options.should_stop))

    def value(intervals):
        return jerk_weight * jerk_integral(model.spline(intervals)) + time_weight * intervals.sum()

    result = solve(h0)
    if result.message == full_space.ACCEPTABLE and not options.should_stop:
        again = solve(result.intervals)
        if again.converged and value(again.intervals) <= value(result.intervals):
            result = again
    if result.converged or result.message == full_space.STOPPED or options.should_stop or (
            not options.fall_back) or (
            result.message == full_space.INFEASIBLE and time_weight == 0
            and problem.interval_count > INFEASIBILITY_CHECK_MAX_INTERVALS):
        return result
    logger.info('full-space solve ended with %s; solving reduced', result.message)
    return None


def prepare_solvers(joint_count: int, interval_counts,
                    options: SolverOptions = SolverOptions()) -> None:
    """
    Build the casadi solvers of these problem sizes ahead of their first solve.

    The dense SQP's is loaded from the solver cache where :func:`compile_solvers` has put it.

    A size's first solve builds its solvers otherwise: 17-140 ms for the dense SQP (3-16
    intervals, 6 joints) and about 15 ms for IPOPT, which was the whole tail of the planner
    node's latency (the slowest 3 of 200 requests of 4 poses, 29-36 ms against at most 6).
    """
    if not full_space.available() or options.finite_differences or (
            options.formulation == 'reduced'):
        return
    caps = {min(options.max_iterations, cap)
            for cap in (dense_sqp.MAX_ITERATIONS, *MIN_TIME_DENSE_ITERATIONS)}
    for count in interval_counts:
        if _dense_size(count, options):
            for cap in sorted(caps):
                dense_sqp.prepare(count, joint_count, cap, use_compiled=options.compiled)
        full_space.prepare(count, joint_count)


def _interval_model(problem: Problem, options: SolverOptions) -> IntervalModel:
    """Return the problem's model: its limit rows the dense SQP's where that may solve it."""
    if not full_space.available() or options.finite_differences or (
            options.formulation == 'reduced') or not _dense_size(problem.interval_count,
                                                                 options):
        return IntervalModel(problem)
    return IntervalModel(problem, lambda: dense_sqp.limit_rows(problem, options.compiled))


def _dense_size(interval_count: int, options: SolverOptions) -> bool:
    """Whether the dense SQP may solve problems of this many intervals."""
    return options.formulation != 'full_space' and (
        interval_count <= dense_sqp.DENSE_MAX_INTERVALS)


def compile_solvers(joint_count: int, interval_counts,
                    options: SolverOptions = SolverOptions(), should_stop=None,
                    starting=None) -> dict:
    """
    Compile the dense SQP of these sizes into the solver cache, unless it is there already.

    Blocks while the C compiler runs (2-13 s a size of 3-9 intervals of 6 joints, once per
    machine: :mod:`.solvers.compiled`); solves of a size then load its library, in this
    process or any other. ``should_stop``: polled while compiling, True ends at once;
    ``starting``: called with the interval count before each compilation. Returns each
    size's status (``'cached'``, ``'compiled'`` or ``'failed'``), for the sizes the dense
    SQP solves.
    """
    if not full_space.available() or options.finite_differences or (
            options.formulation == 'reduced' or not options.compiled):
        return {}
    statuses = {}
    for count in interval_counts:
        if should_stop is not None and should_stop():
            break
        if _dense_size(count, options):
            statuses[count] = dense_sqp.compile_solver(count, joint_count, should_stop,
                                                       starting)
    return statuses


def _solve_fixed_time(model, duration, h0, options):
    """Phase: the jerk optimum at fixed time, in full space or reduced (``SolverOptions``)."""
    if 'full_space' in solvers(model.problem, options):
        result = _solve_in_casadi(model, h0, options)
        if result is not None:
            return _as_sqp_result(result, duration)
    return _solve_jerk_at_time(model, duration, h0, options)


def _as_sqp_result(result, scale=1.0) -> SqpResult:
    """Return a casadi solver's result in the reduced solver's terms: x = intervals / scale."""
    return SqpResult(result.intervals / scale, result.converged, result.iterations,
                     f'casadi: {result.message}', result.solver)


def _solve_minimax_ratio(model, duration, h0, options):
    """Phase: the least largest ratio of peak to limit at fixed total time (local)."""
    problem = model.problem
    scale = duration
    k = h0.size

    def objective(y):
        gradient = np.zeros(k + 1)
        gradient[-1] = 1.0
        return y[-1], gradient

    def bound(y, row_count):
        derivative = np.zeros((row_count, y.size))
        derivative[:, -1] = 1.0
        return np.full(row_count, y[-1]), derivative

    start_ratio = np.max(np.abs(limit_ratios(model.spline(h0), problem.limits)))
    lower = np.concatenate([np.full(k, problem.min_interval / scale), [0.0]])
    anchor_inequality, anchor_equality = _anchor_rows(problem, scale, extra=1)
    equality = _stacked(_total_time_constraint(k, extra=1), anchor_equality)
    return _solve_with_active_rows(
        _LimitRows(model, scale, bound),
        lambda y0, rows: minimize_sqp(objective, y0, lower, _stacked(rows, anchor_inequality),
                                      equality, options),
        np.concatenate([h0 / scale, [start_ratio]]), options)


def _scaled_shape(model):
    """Return the proportional shape (paper Eq. 20) at its time-scaling minimum T, s."""
    shape = proportional_intervals(model.problem)
    return shape * _scaled_minimum_time(model, shape)


def _feasible_start(model):
    """
    Intervals at which every limit holds, by time scaling of the proportional shape.

    For rest-to-rest motion, scaling all intervals by c scales velocity by 1/c,
    acceleration by 1/c^2 and jerk by 1/c^3, so the first guess is exact; otherwise the
    time is stretched until the limits hold. None when stretching does not help (end
    velocities that no stretch can reconcile with the via points).
    """
    problem = model.problem
    shape = proportional_intervals(problem)
    duration = _scaled_minimum_time(model, shape) * (1 + 1e-9)
    for _ in range(80):
        if _exactly_feasible(model.spline(shape * duration), problem):
            return shape * duration
        duration *= 1.25
    return None


def scaled_feasible_time(problem: Problem, shape) -> float:
    """
    Return the smallest T (s) at which intervals ``T * shape`` meet every limit.

    ``shape`` sums to 1; found by time scaling, exact for rest-to-rest problems.
    """
    return float(_scaled_minimum_time(IntervalModel(problem), np.asarray(shape, dtype=float)))


def _scaled_minimum_time(model, shape):
    """Smallest T at which ``shape`` (summing to 1) meets every limit, by time scaling."""
    ratios = exact_peaks(model.spline(shape), model.problem.limits).ratios.max(axis=1)
    return max(ratios[0], np.sqrt(ratios[1]), np.cbrt(ratios[2]),
               model.problem.min_interval / shape.min())


def _solve_min_time_at_rest(model, options):
    """
    Minimum time for rest-to-rest motion as a minimax over the interval shape.

    Scaling every interval by c scales velocity by 1/c, acceleration by 1/c^2 and jerk by
    1/c^3 (the virtual positions do not change), so with h = T x, sum x = 1, the limits
    read u^k >= ratio_k(T0 x) for k = 1, 2, 3 with T = u T0. Every iterate's shape maps to
    a feasible T by scaling, and the best one seen is kept. The problem is not convex, so
    it starts from three shapes: proportional (Eq. 20), uniform, and the jerk-optimal
    shape at the proportional shape's feasible time.
    """
    problem = model.problem
    proportional = proportional_intervals(problem)
    best = {'time': _scaled_minimum_time(model, proportional), 'shape': proportional}
    jerk_optimal = _solve_jerk_at_time(model, best['time'] * (1 + 1e-6),
                                       proportional * best['time'], options).x
    iterations = 0
    for shape in (proportional, np.full(proportional.size, 1 / proportional.size),
                  jerk_optimal / jerk_optimal.sum()):
        result = _minimax_shape(model, shape, best, options)
        iterations += result.iterations
    return (best['shape'] * best['time'] * (1 + 1e-9),
            SqpResult(result.x, result.converged, iterations, result.message))


def _minimax_shape(model, shape, best, options):
    """One start of :func:`_solve_min_time_at_rest`; updates ``best`` in place."""
    problem = model.problem
    reference = _scaled_minimum_time(model, shape)
    k = shape.size
    powers = _ratio_powers(problem)

    def keep_best(x):
        if np.all(x > 0):
            x = x / x.sum()
            time_needed = _scaled_minimum_time(model, x)
            if time_needed < best['time']:
                best.update(time=time_needed, shape=x)

    def objective(y):
        keep_best(y[:-1])
        gradient = np.zeros(k + 1)
        gradient[-1] = 1.0
        return y[-1], gradient

    def bound(y, row_count):
        u = y[-1]
        derivative = np.zeros((row_count, y.size))
        derivative[:, -1] = powers * u**(powers - 1)
        return u**powers, derivative

    def interval_values(y):
        return y[-1] * reference * y[:-1] / problem.min_interval - 1

    def interval_jacobian(y):
        scale = reference / problem.min_interval
        return np.hstack([np.diag(np.full(k, y[-1] * scale)), (scale * y[:-1])[:, None]])

    def solve(y0, rows):
        if rows is None:
            inequality = (interval_values, interval_jacobian)
        else:
            inequality = (lambda y: np.concatenate([rows[0](y), interval_values(y)]),
                          lambda y: np.vstack([rows[1](y), interval_jacobian(y)]))
        return minimize_sqp(objective, y0, np.full(k + 1, 1e-9), inequality,
                            _total_time_constraint(k, extra=1), options)

    result = _solve_with_active_rows(_LimitRows(model, reference, bound), solve,
                                     np.concatenate([shape, [1.0]]), options)
    keep_best(result.x[:-1])
    return result


def _ratio_powers(problem):
    """Return the time-scaling power (1, 2 or 3) of every row of :func:`limit_ratios`."""
    n, N = problem.knot_count, problem.joint_count
    counts = (n - 2, n - 1, n - 2, n - 1)
    return np.concatenate([np.full(c * N, p) for c, p in zip(counts, (1, 1, 2, 3))])


def _solve_min_time(model, options):
    """
    Phase: minimise T = sum h subject to the limits.

    With few intervals the dense SQP runs first (:data:`.solvers.policy.MIN_TIME_DENSE_STARTS`).
    Then in full space IPOPT starts from the time-scaled proportional shape (feasible or
    not), then, failing that, from the others of :data:`.solvers.policy.MIN_TIME_STARTS`; an
    answer is kept when it converged and meets every limit exactly. Otherwise the reduced
    solver runs, from a feasible start: without rest at both ends, time scaling is not exact
    and SLSQP works on h directly; the shortest feasible iterate it evaluates is kept, so the
    result is never longer than the feasible start, and SLSQP restarts from it while it stops
    unconverged (:data:`MIN_TIME_RESTARTS`).
    """
    problem = model.problem
    feasible = functools.cache(lambda: _feasible_start(model))
    formulations = solvers(problem, options, 'min_time')
    if 'full_space' in formulations:
        starts = _minimum_time_starts(model, feasible)
        cap = minimum_time_iterations(problem)
        if 'dense_sqp' in formulations:
            found, iterate = _minimum_time_dense_starts(model, starts, options)
            if found is not None:
                return found
            if iterate is not None and not options.should_stop:
                found = _minimum_time_in_full_space(model, iterate, options, cap)
                if found is not None and found[0].sum() <= ITERATE_DRIFT * iterate.sum():
                    return found
        # Each start under the policy's cap, then again under the options' own, before the
        # reduced solver.
        attempts = [(name, cap) for name in MIN_TIME_STARTS]
        if cap is not None:
            attempts += [(name, None) for name in MIN_TIME_UNCAPPED_STARTS]
        for name, iterations in attempts:
            if starts[name]() is None or options.should_stop:
                continue
            found = _minimum_time_in_full_space(model, starts[name](), options, iterations)
            if found is not None:
                return found
    if problem.boundary.is_at_rest:
        return _solve_min_time_at_rest(model, options)
    h0 = feasible()
    if h0 is None:
        return None, None
    iterations = 0
    for _ in range(MIN_TIME_RESTARTS + 1):
        h, result = _shortest_feasible_iterate(model, h0, options)
        iterations += result.iterations
        if result.converged or h.sum() >= h0.sum() * (1 - 1e-9) or options.should_stop:
            break
        h0 = h
    return h, replace(result, iterations=iterations)


def _shortest_feasible_iterate(model, h0, options):
    """
    One SLSQP run of the reduced minimum time from feasible intervals ``h0`` (s).

    Returns the shortest intervals evaluated that meet every limit, and the run's result.
    """
    problem = model.problem
    scale = h0.sum()
    best = {'intervals': h0}

    def objective(x):
        h = x * scale
        if h.sum() < best['intervals'].sum() and np.all(h >= problem.min_interval) and (
                _exactly_feasible(model.spline(h), problem)):
            best['intervals'] = h
        return x.sum(), np.ones(x.size)

    lower = np.full(h0.size, problem.min_interval / scale)
    result = _solve_with_active_rows(
        _LimitRows(model, scale),
        lambda y0, rows: minimize_sqp(objective, y0, lower, rows, None, options),
        h0 / scale, options)
    objective(result.x)
    return best['intervals'], result


def _minimum_time_starts(model, feasible):
    """Return the minimum-time starts by name (solvers.policy), each a function of nothing."""
    scaled = _scaled_shape(model)
    return {'scaled': lambda: scaled, 'feasible': feasible,
            'uniform': lambda: np.full(scaled.size, scaled.sum() / scaled.size),
            'half': lambda: scaled / 2, 'quarter': lambda: scaled / 4,
            'half_short_first': lambda: _short_first(scaled / 2, model.problem.min_interval)}


def _short_first(intervals, min_interval):
    """Return ``intervals`` (s) with the first, virtual, one at 3 % (min_interval at least)."""
    short = np.array(intervals, dtype=float)
    short[0] = max(short[0] * 0.03, min_interval)
    return short


def _minimum_time_dense_starts(model, starts, options):
    """
    Return the dense SQP's minimum time (from the first start giving one) and IPOPT's start.

    The minimum time is its intervals and result, or None. Where an earlier start's last
    iterate, nearly feasible, is much shorter than the answer
    (:data:`.solvers.policy.SLOWER_BASIN`), the answer is likely the slower kind of local
    minimum: the SQP scaled by that iterate, or where it fails IPOPT from that iterate with
    its real intervals stretched (:data:`.solvers.policy.FAST_BASIN_STRETCH`), replaces it
    if it finds a shorter T (of the recorded requests, 6 of 8 without IPOPT). Where no start
    gives one, the SQP runs once more from the shortest last iterate that nearly meets
    every limit (within :data:`.solvers.policy.SLOWER_BASIN_RATIO`), its variables scaled
    by that iterate (:func:`.dense_sqp.solve_dense`); where that fails too, the second
    value is that iterate, or None: IPOPT's first start. Of the 200 recorded node requests
    3 rather than 0 are answered so and 9 go to IPOPT; of 200 4-pose requests taking over
    30 ms into the previous plan, 28 and 9 (37 had gone to IPOPT at 20-60 ms each), at the
    same T as before on all 400. An answer longer than a start that meets every limit is no
    minimum and is dropped with its iterate (:func:`_beyond_feasible_start`).
    """
    iterates = []
    for name in MIN_TIME_DENSE_STARTS:
        if options.should_stop:
            return None, None
        found, iterate = _minimum_time_dense(model, starts[name](), options)
        if found is not None and _beyond_feasible_start(found[0], starts):
            logger.info('dense SQP minimum time T = %.6g s is beyond a feasible start',
                        found[0].sum())
            continue
        if found is not None:
            break
        iterates.append(iterate)
    near = [h for h in iterates if _nearly_feasible(model, h)]
    if found is None:
        shortest = min(near, key=np.sum, default=None)
        if shortest is None or options.should_stop:
            return None, shortest
        # The SQP once more from there, its variables scaled by that iterate.
        found, _ = _minimum_time_dense(model, shortest, options, scaled=True)
        if found is None or _beyond_feasible_start(found[0], starts):
            return None, shortest
        return found, None
    for iterate in near:
        if found[0].sum() > SLOWER_BASIN * iterate.sum() and not options.should_stop:
            faster, _ = _minimum_time_dense(model, iterate, options, scaled=True)
            if faster is None or faster[0].sum() >= found[0].sum():
                faster = _minimum_time_in_full_space(
                    model, _later_stretched(iterate, FAST_BASIN_STRETCH), options,
                    minimum_time_iterations(model.problem))
            if faster is not None and faster[0].sum() < found[0].sum():
                return faster, None
    return found, None


def _later_stretched(intervals, stretch):
    """Return ``intervals`` (s) with all but the first, virtual, one ``stretch`` x longer."""
    later = np.array(intervals, dtype=float)
    later[1:] *= stretch
    return later


def _beyond_feasible_start(intervals, starts) -> bool:
    """
    Whether minimum-time ``intervals`` are longer than the feasible start (time scaling).

    The SQP restarted from an unconverged iterate can converge far off: on recorded
    request 195, with 12 + 28 iterations (:data:`.solvers.policy.MIN_TIME_DENSE_ITERATIONS`),
    to T = 1.3e10 s, every limit holding, where the scaled shape takes 0.95 s.
    """
    if intervals.sum() <= starts['scaled']().sum():
        return False
    feasible = starts['feasible']()
    return feasible is not None and intervals.sum() > feasible.sum()


def _start_near_minimum_time(model, h0, options):
    """
    Return the fixed-time start: ``h0`` (s), or a dense minimum time stretched to T.

    ``h0`` is the proportional shape at T. Below the shape's time-scaling T (a moving start,
    T near its minimum) it breaks the limits and the dense SQP often fails from it; the dense
    SQP's minimum time, a few milliseconds, then starts it instead when it is no longer than
    T (:func:`.solvers.policy.minimum_time_first`): from the first of its starts that gives
    one, or a nearly feasible last iterate (:func:`_nearly_feasible`) that meets every
    limit once stretched to T, which is as good a start; failing that, the stretched
    iterate nearest to the limits. Where an iterate is longer than T, the SQP scaled by it
    runs from there, as where no start gives a minimum time
    (:func:`_minimum_time_dense_starts`), and the next start follows where that fails too
    (an iterate had run to hours). On the
    recorded node requests at 1.02 x their minimum T: the dense SQP solves 195 of 200 from
    it (190 without the scaled run, 118 from the shape), 198 at the reference's objective;
    with the minimum time itself required (both starts, then IPOPT), 197 at the reference,
    one at 3.8 x its objective, p90 14 rather than 10 ms; with the scaled run from every
    nearly feasible iterate, 197 solved but 197 at the reference (request 68 at 3.8 x). On
    the early takeovers (:func:`jerk_planner.bench.early_takeovers`) at 1.02 x: 200 at the
    reference rather than 198 with the first nearly feasible iterate stretched whatever
    its limits, IPOPT 6 rather than 10 times and SLSQP never rather than 3 times (0.13-0.8
    s each); on the recorded ones IPOPT 3 rather than 4 times, the same 198.
    """
    problem = model.problem
    duration = h0.sum()
    if 'dense_sqp' not in solvers(problem, options) or options.should_stop:
        return h0
    starts = _minimum_time_starts(model, lambda: None)
    if not minimum_time_first(problem, starts['scaled']().sum()):
        return h0
    beyond = []
    for name in MIN_TIME_DENSE_STARTS:
        if options.should_stop:
            break
        found, iterate = _minimum_time_dense(model, starts[name](), options)
        fastest = found[0] if found is not None else (
            iterate if _nearly_feasible(model, iterate) else None)
        if found is None and fastest is not None and fastest.sum() > duration:
            scaled, _ = _minimum_time_dense(model, iterate, options, scaled=True)
            fastest = fastest if scaled is None else scaled[0]
            found = scaled
        if fastest is None or (found is None and fastest.sum() > duration):
            continue
        if fastest.sum() > duration:
            return h0
        stretched = fastest * (duration / fastest.sum())
        worst = np.abs(model.limit_ratios(stretched)).max()
        if found is not None or worst <= 1.0:
            return stretched
        beyond.append((worst, stretched))
    return min(beyond, key=lambda pair: pair[0], default=(None, h0))[1]


def _nearly_feasible(model, intervals) -> bool:
    """Whether ``intervals`` meet every limit to :data:`.solvers.policy.SLOWER_BASIN_RATIO`."""
    return bool(np.abs(model.limit_ratios(intervals)).max() < SLOWER_BASIN_RATIO)


def _minimum_time_dense(model, start, options, scaled=False):
    """
    Return the dense SQP's minimum time from ``start`` and its last iterate (s).

    The minimum time is its intervals and result, or None. Where the SQP ends unconverged,
    its last iterate is moved onto its active limit rows (where it is beyond them) and kept
    if it is then within :data:`STATIONARITY_TOLERANCE` of a KKT point
    (:mod:`.solvers.vertex`), stretched in time where it is still a little beyond a limit
    (:func:`.vertex.stretched_within_limits`), or where that breaks another limit, moved
    towards the jerk optimum on the servo grid (:func:`_kkt_point_within_limits`); its
    result says so. Otherwise the SQP runs again from its last iterate
    (:data:`.solvers.policy.MIN_TIME_DENSE_ITERATIONS`); a KKT point neither rescues runs
    again too. ``scaled``: its variables are the intervals divided by each run's start
    (:func:`.dense_sqp.solve_dense`).
    """
    problem = model.problem
    iterate = np.maximum(start, problem.min_interval)
    for cap in MIN_TIME_DENSE_ITERATIONS:
        result = model.counted(dense_sqp.solve_dense(
            problem, model.spline(iterate), SOLVER_MARGIN,
            max_iterations=min(options.max_iterations, cap), jerk_weight=0.0,
            time_weight=1.0, use_compiled=options.compiled, scaled=scaled))
        intervals = result.intervals
        if not result.converged:
            intervals = vertex.onto_active_rows(model, result.intervals, SOLVER_MARGIN)
            residual = vertex.stationarity(model, intervals)
            stretched = (vertex.stretched_within_limits(model, intervals, SOLVER_MARGIN)
                         if residual <= STATIONARITY_TOLERANCE else None)
            how = 'stretched by {:.1e} to meet them'
            if stretched is None and residual <= STATIONARITY_TOLERANCE:
                stretched = _kkt_point_within_limits(model, intervals, options)
                how = ('moved towards the jerk optimum on the servo grid, {:.1e} longer, to '
                       'meet them')
            if stretched is not None:
                stretch = stretched.sum() / intervals.sum() - 1
                result = replace(result, intervals=stretched, converged=True, message=(
                    f'{result.message}, {REPAIRED} (KKT residual {residual:.1e}'
                    + (f', {how.format(stretch)})' if stretch else ')')))
        if result.converged or options.should_stop:
            break
        iterate = np.maximum(result.intervals, problem.min_interval)
    if not result.converged or not _exactly_feasible(model.spline(result.intervals), problem):
        logger.info('dense SQP minimum time ended with %s', result.message)
        return None, intervals
    return (result.intervals, _as_sqp_result(result)), intervals


def _kkt_point_within_limits(model, intervals, options):
    """
    Return a KKT point a little beyond a limit (s) moved within every limit, or None.

    Where stretching it in time breaks another limit (a moving start: a row that grows
    with the first intervals), the jerk optimum at the next whole number of servo periods
    (:func:`_on_servo_grid` at the first period, the dense SQP alone: with IPOPT and SLSQP
    after it, one such repair had taken 0.37 s; at later periods an early takeover's T
    came out 2 ms above IPOPT's), a T that the plan gets anyway, meets every limit; the
    point nearest the KKT point on the way there that meets them has a limit active
    (:func:`.vertex.towards_within_limits`), a minimum time. On 1400 4-pose requests of the
    latency bench's kind (7 chains of 200 1-3 deg rolls, each taking over 12-30 ms into
    the previous plan), IPOPT's minimum time ran 19 rather than 33 times (1154 rather than
    1953 iterations, at 0.7-1 ms each), the dense SQP's iterations 4 % fewer, the same T
    on all; on the recorded and early-takeover requests the same solves.
    """
    if np.abs(model.limit_ratios(intervals)).max() > 1 + vertex.STRETCH_BAND:
        return None
    moved = _on_servo_grid(model, intervals, replace(options, fall_back=False),
                           periods=1)
    if not _exactly_feasible(model.spline(moved), model.problem):
        return None
    nearest = vertex.towards_within_limits(model, intervals, moved, SOLVER_MARGIN)
    return nearest if _exactly_feasible(model.spline(nearest), model.problem) else moved


def _minimum_time_in_full_space(model, start, options, cap=None):
    """
    Return IPOPT's minimum-time intervals and result from ``start``, or None if unverified.

    ``cap``: at most this many iterations (None: the options' own).
    """
    if cap is not None:
        options = replace(options, max_iterations=min(options.max_iterations, cap))
    result = _solve_in_casadi(model, start, options, jerk_weight=0.0, time_weight=1.0)
    if result is None or not result.converged or not _exactly_feasible(
            model.spline(result.intervals), model.problem):
        return None
    return result.intervals, _as_sqp_result(result)


def _on_servo_grid(model, intervals, options, periods=GRID_STEPS):
    """
    Intervals whose total T is a whole number of servo periods, at or just above their own.

    The node publishes every sample at ``k * servo_period``, the last one included. The
    intervals are stretched to the next multiple of the period. Where that breaks a limit
    (a moving start or end does not scale with time), all but the first, virtual, interval
    are stretched instead, so that the start's motion plays out as at the minimum; where
    that breaks one too, least-norm steps that keep T move the uniformly stretched
    intervals within the limits (:func:`.vertex.within_limits_at_time`); failing that, the
    jerk optimum at that T is solved, or the extra time shared anew about a virtual knot
    (:func:`_at_grid_time`), and then at each of the next periods, ``periods``
    in all. Returns ``intervals`` itself when none of these meets every limit. On the 200
    recorded node requests and 200 taking over 30 ms into the previous plan, the uniform
    stretch holds on 296 of 400 and the later one on 72 of the other 104, each solve there
    having taken 9 ms on average (up to 40, with IPOPT). Of the solves left, the steps
    replace 8 of 8 on the recorded requests (solver iterations 4498 rather than 4628) and
    7 of 12 on 200 4-pose requests taking over 30 ms into the previous plan (12570 rather
    than 13167; p99 76 rather than 97 ms as the node plans them, :func:`.request.plan_request`),
    the same T on all; the jerk integral is up to 6 % higher on 6 of those 200, where the
    solved jerk optimum had been the plan.
    """
    problem = model.problem
    period = problem.servo_period
    steps = np.ceil(intervals.sum() / period - 1e-9)
    for extra in range(periods):
        duration = (steps + extra) * period
        stretched = intervals * (duration / intervals.sum())
        if _exactly_feasible(model.spline(stretched), problem):
            return stretched
        later = _later_stretched(intervals, (duration - intervals[0]) / intervals[1:].sum())
        if _exactly_feasible(model.spline(later), problem):
            return later
        moved = vertex.within_limits_at_time(model, stretched, SOLVER_MARGIN)
        if moved is not None and _exactly_feasible(model.spline(moved), problem):
            return moved
        if options.should_stop:
            break
        solved = _at_grid_time(model, intervals, duration, stretched, options)
        if solved is not None:
            return solved
    return intervals


def _at_grid_time(model, intervals, duration, stretched, options):
    """
    Return intervals (s) summing to ``duration`` that meet every limit, or None.

    ``intervals`` are a minimum time, ``stretched`` the same scaled to ``duration``. The
    jerk optimum at ``duration`` from ``stretched`` by the dense SQP, converged; failing that,
    ``intervals`` with the extra time shared anew by the two about the end's virtual knot,
    then the start's (:func:`.vertex.split_at_virtual_knot`), moved within the limits
    (:func:`.vertex.within_limits_at_time`); failing that, the jerk optimum by IPOPT and
    SLSQP, where the options fall back. On 1,600 4-pose requests of the latency rows'
    kind (8 chains of 200 1-3 deg rolls) IPOPT had run here 12 times (17-107 iterations,
    11-76 ms); the split meets every limit on 10 of them in 2-5 ms. IPOPT then ran 10
    rather than 21 times on those requests (744 rather than 1103 iterations), the same T
    on all, the jerk integral higher on 12 (by up to 3.8 %, after the polish at the
    minimum T); on the early takeovers' minimum times IPOPT ran once rather than 3 times,
    the same T; on the recorded requests the same solves.
    """
    problem = model.problem
    if 'dense_sqp' in solvers(problem, options):
        dense = _solve_fixed_time(model, duration, stretched, replace(options, fall_back=False))
        solved = dense.x * duration
        if dense.converged and _usable(problem, solved) and _exactly_feasible(
                model.spline(solved), problem):
            return solved
        options = replace(options, formulation='full_space')
    for first in (intervals.size - 2, 0):
        if options.should_stop:
            return None
        moved = vertex.within_limits_at_time(
            model, vertex.split_at_virtual_knot(model, intervals, duration, first),
            SOLVER_MARGIN)
        if moved is not None and abs(moved.sum() - duration) <= 1e-12 * duration and (
                _exactly_feasible(model.spline(moved), problem)):
            return moved
    if not options.fall_back or options.should_stop:
        return None
    solved = _solve_fixed_time(model, duration, stretched, options).x * duration
    if _usable(problem, solved) and _exactly_feasible(model.spline(solved), problem):
        return solved
    return None


def minimum_time_from(problem: Problem, start, options: SolverOptions = SolverOptions()):
    """
    Return the minimum-time intervals (s) IPOPT finds from ``start`` (s), or None.

    One local solve in full space, verified on the exact peaks: the building block of a
    multi-start reference (None also without casadi).
    """
    if not full_space.available():
        return None
    found = _minimum_time_in_full_space(IntervalModel(problem),
                                        np.maximum(np.asarray(start, dtype=float),
                                                   problem.min_interval), options)
    return None if found is None else found[0]


def minimum_time_intervals(problem: Problem,
                           options: SolverOptions = SolverOptions()) -> np.ndarray | None:
    """
    Return the intervals (s) of the shortest T found at which every limit holds.

    A local minimum, before the planner stretches it onto the servo grid; None when no
    feasible T was found.
    """
    h, _ = _solve_min_time(_interval_model(problem, options), options)
    return h


def minimum_feasible_time(problem: Problem,
                          options: SolverOptions = SolverOptions()) -> float | None:
    """Return the smallest total time (s) found at which every limit holds (local)."""
    h = minimum_time_intervals(problem, options)
    return None if h is None else float(h.sum())


def _solve_time_jerk(model, options):
    """
    Phase: minimise k_T T + k_J * jerk integral subject to the limits.

    Both formulations start at 1.5 x the minimum time of the scaled proportional shape;
    IPOPT does not need that start to be feasible, SLSQP does.
    """
    problem = model.problem
    weights = problem.weights
    h0 = _feasible_start(model)
    if 'full_space' in solvers(problem, options, 'time_jerk'):
        start = _scaled_shape(model) if h0 is None else h0
        result = _solve_in_casadi(model, 1.5 * start, options, weights.jerk, weights.time)
        if result is not None and result.converged:
            return result.intervals, _as_sqp_result(result)
    if h0 is None:
        return None, None
    h0 = h0 * 1.5
    scale = h0.sum()
    reference = weights.time * h0.sum() + weights.jerk * jerk_integral(model.spline(h0))

    def objective(x):
        spline, sensitivity = model.sensitivity(x * scale)
        value = weights.time * x.sum() * scale + weights.jerk * jerk_integral(spline)
        gradient = (weights.time + weights.jerk * jerk_integral_gradient(spline, sensitivity))
        return value / reference, gradient * scale / reference

    lower = np.full(h0.size, problem.min_interval / scale)
    result = _solve_with_active_rows(
        _LimitRows(model, scale),
        lambda y0, rows: minimize_sqp(objective, y0, lower, rows, None, options),
        h0 / scale, options)
    return result.x * scale, result


def _describe_peaks(peaks: Peaks) -> str:
    worst = peaks.ratios.max(axis=1)
    return f'peak ratios v {worst[0]:.3f}, a {worst[1]:.3f}, j {worst[2]:.3f}'


def _provenance(result: SqpResult, usable=True) -> dict:
    """Return the ``solver`` and ``converged`` fields of a plan from the run that made it."""
    if not usable:
        return {'solver': 'start', 'converged': False,
                'detail': f'{result.solver} ended unusable ({result.message}), these are the '
                          'start intervals'}
    converged = bool(result.converged)
    return {'solver': result.solver, 'converged': converged,
            'detail': '' if converged else f'{result.solver} stopped unconverged '
                                           f'({result.message})'}


def _finish(problem, spline, status, iterations, started, message, detail='',
            **extra) -> Plan:
    """
    Verify ``spline`` on its servo-period samples and return the plan.

    A feasible plan whose solver did not converge says so in its message (``detail``: how
    the solver ended), so that it is never taken for the optimum. A spline longer than
    ``problem.max_execution_time`` is not sampled: ProblemError says how long it is.
    """
    duration = float(spline.intervals.sum())
    if duration > problem.max_execution_time:
        raise ProblemError(f'{problem.mode.value}: the plan needs T = {duration:.6g} s, beyond '
                           f'max_execution_time {problem.max_execution_time:g} s ({message})')
    if status is PlanStatus.OK and detail:
        message += f'; not the optimum: {detail}'
    samples = sample(spline, problem.servo_period)
    peaks = sampled_peaks(samples, problem.limits)
    if status is PlanStatus.OK and not within_limits(peaks):
        limit, joint, ratio = peaks.worst()
        status = PlanStatus.NOT_CONVERGED
        message = (f'verification failed: {limit} of {problem.joint_names[joint]} reaches '
                   f'{ratio:.6f} of its limit on the {problem.servo_period:g} s samples')
    if problem.anchoring is not None:
        message += f', knots within {retiming(problem, spline.intervals) * 1e3:.3g} ms of nominal'
    plan = Plan(problem, status, spline, jerk_integral(spline), peaks, samples, iterations,
                time.perf_counter() - started, message, **extra)
    logger.debug('plan: %s', plan.message)
    return plan


def _infeasible_fixed_time(model, duration, h0, started, options):
    problem = model.problem
    minimax = _solve_minimax_ratio(model, duration, h0, options)
    h = minimax.x[:-1] * duration
    h *= duration / h.sum()
    # SLSQP far from any feasible point can end worse than it started (a 10-point case at
    # 0.3 x its minimum T ended at 1.8e7 x the jerk limit): the start is then the answer.
    if not _usable(problem, h) or _worst_ratio(model, h) > _worst_ratio(model, h0):
        h = h0
    spline = model.spline(h)
    ratios = exact_peaks(spline, problem.limits)
    limit, joint, ratio = ratios.worst()
    if ratio <= 1 - 1e-9 and _anchoring_holds(problem, h):
        retry = _solve_jerk_at_time(model, duration, h, options)
        candidate = model.spline(retry.x * duration)
        if _exactly_feasible(candidate, problem):
            peaks = exact_peaks(candidate, problem.limits)
            return _finish(problem, candidate, PlanStatus.OK, model.iterations, started,
                           f'fixed_time T={duration:g} s, {_describe_peaks(peaks)}',
                           **_provenance(retry))
        return _finish(problem, spline, PlanStatus.OK, model.iterations, started,
                       f'fixed_time T={duration:g} s (least-peak intervals), '
                       f'{_describe_peaks(ratios)}', solver=minimax.solver, converged=False,
                       detail='the jerk optimum was not found, these are the least-peak '
                              'intervals')
    if not _is_anchored(problem):
        fastest, _ = _solve_min_time(model, options)
        t_min = None if fastest is None else float(fastest.sum())
        minimum = 'minimum feasible T = ' + ('unknown' if t_min is None else f'{t_min:.6g} s')
        if t_min is not None and t_min <= duration:
            # At rest the minimum-time intervals stretched to T meet every limit, so the
            # solver's budget ran out first (Case A after one SLSQP iteration had read
            # "cannot be met ... minimum feasible T = 8.92 s" at 9.1 s). From a moving start
            # or to a moving end a longer T need not be feasible: recorded node request 126
            # is, by continuation from its minimum T, up to 1.12 x it, and at 1.2 x no
            # solver finds intervals.
            stretched = model.spline(fastest * (duration / t_min))
            if _exactly_feasible(stretched, problem):
                return _finish(problem, stretched, PlanStatus.OK, model.iterations, started,
                               f'fixed_time T={duration:g} s (the minimum-time intervals '
                               f'stretched to T), '
                               f'{_describe_peaks(exact_peaks(stretched, problem.limits))}',
                               solver=minimax.solver, converged=False,
                               detail='the solver stopped before it found the jerk optimum')
            return _finish(problem, spline, PlanStatus.NOT_CONVERGED, model.iterations,
                           started,
                           f'not converged at T={duration:g} s: no intervals meeting every '
                           f'limit were found (the least peak found is {ratio:.3f} x the '
                           f'{limit} limit of {problem.joint_names[joint]}); the minimum '
                           f'feasible T is {t_min:.6g} s, but with a moving start or end a '
                           f'longer T need not be feasible (the minimum-time intervals '
                           f'stretched to T break a limit)',
                           min_feasible_time=t_min, best_ratio=ratio, solver=minimax.solver,
                           converged=False)
    else:
        t_min = _anchored_stretch(problem, ratios) * duration if (
            problem.boundary.is_at_rest) else None
        tolerance = problem.anchoring.tolerances[1:-1]
        minimum = (f'with every via point within retiming_tolerance '
                   f'{tolerance.min() if tolerance.size else 0:g} s of its nominal time' + (
                       '' if t_min is None else
                       f'; the least-peak plan scaled in time meets the limits at T = '
                       f'{t_min:.6g} s'))
    kind = LIMIT_NAMES.index(limit)
    peak = ratios.values[kind, joint]
    limit_value = problem.limits.as_rows()[kind, joint]
    message = (f'infeasible at T={duration:g} s: the {limit} limit of '
               f'{problem.joint_names[joint]} cannot be met, the least peak found is '
               f'{ratio:.3f} x the limit ({peak:.6g} > {limit_value:.6g}); {minimum}')
    return _finish(problem, spline, PlanStatus.INFEASIBLE, model.iterations, started, message,
                   min_feasible_time=t_min, best_ratio=ratio, solver=minimax.solver,
                   converged=bool(minimax.converged))


#: How far below ``min_interval`` a solver's interval may be, s: IPOPT relaxes its bounds
#: by 1e-8 (its ``bound_relax_factor``), and an interval at a 1 ms ``min_interval`` comes
#: back 1e-8 s below it. Taken for unusable, such an answer had sent a minimum time's T on
#: the servo grid through three more IPOPT solves (50-70 ms each) and the plan to the
#: infeasibility diagnosis; raised onto the bound, the spline broke a jerk limit by 6e-5.
BOUND_RELAXATION = 2e-8


def _usable(problem: Problem, intervals) -> bool:
    """Whether a solver's intervals are finite and at least ``min_interval`` (to IPOPT's)."""
    return bool(np.all(np.isfinite(intervals)) and np.all(
        intervals >= problem.min_interval * (1 - 1e-6) - BOUND_RELAXATION))


def _worst_ratio(model, intervals) -> float:
    """Largest ratio of peak to limit of the spline at ``intervals``."""
    return float(exact_peaks(model.spline(intervals), model.problem.limits).ratios.max())


def _anchored_stretch(problem, peaks: Peaks) -> float:
    """
    Factor c by which stretching every time makes an anchored rest-to-rest plan feasible.

    Scaling time by c divides velocity by c, acceleration by c^2 and jerk by c^3, and keeps
    every knot at its (stretched) nominal time.
    """
    ratios = peaks.ratios.max(axis=1)
    return float(max(ratios[0], np.sqrt(ratios[1]), np.cbrt(ratios[2]), 1.0) * (1 + 1e-9))


def plan(problem: Problem, initial_intervals=None,
         options: SolverOptions = SolverOptions()) -> Plan:
    """
    Plan the jerk-optimal trajectory of ``problem`` (paper Sec. II).

    Parameters
    ----------
    problem : Problem
        What to plan.
    initial_intervals : array_like, shape (n-1,), optional
        Starting intervals in s (scaled to T in ``fixed_time``); by default proportional to
        the slowest joint's travel time (paper Eq. 20).
    options : SolverOptions
        Iteration cap per phase and the gradient method.

    Returns
    -------
    Plan
        With status ``OK``, ``INFEASIBLE`` or ``NOT_CONVERGED``. Raises ProblemError only
        when the plan found is longer than ``problem.max_execution_time`` (a minimum time
        under tiny limits), whose samples are not made. Past the options' deadline, the
        best iterate so far, verified; if it is not feasible, the message says that the
        deadline stopped the solver. Raises :class:`.sqp.Preempted` once the options'
        ``preempted()`` is True (the solver stopped at its next iteration).

    """
    result = _plan(problem, initial_intervals, options)
    if options.preempted is not None and options.preempted():
        raise Preempted('superseded by a newer request')
    if options.should_stop and not result.feasible:
        return replace(result,
                       message=f'{result.message} (the solver stopped at its deadline)')
    return result


def _plan(problem: Problem, initial_intervals, options: SolverOptions) -> Plan:
    started = time.perf_counter()
    model = _interval_model(problem, options)
    if problem.mode is Mode.FIXED_TIME:
        duration = float(problem.execution_time)
        if initial_intervals is None and _is_anchored(problem):
            h0 = anchored_intervals(problem)
        elif initial_intervals is None:
            h0 = _start_near_minimum_time(model, proportional_intervals(problem, duration),
                                          options)
        else:
            h0 = _scaled_to(initial_intervals, duration)
        h0 = _at_least(h0, duration, problem.min_interval)
        start = model.spline(h0)
        negligible = _negligible_start(start, problem)
        if negligible is not None:
            return _finish(problem, start, PlanStatus.OK, model.iterations, started,
                           _negligible_message(duration, *negligible),
                           solver='negligible_jerk', converged=True)
        result = _solve_fixed_time(model, duration, h0, options)
        h = result.x * duration
        usable = _usable(problem, h) and abs(h.sum() - duration) <= 1e-6 * duration
        # Exactly T: a solver's sum may be off by its tolerance, and the last servo period
        # of the samples would be as much longer than the others (a jerk at its limit,
        # differenced over the published samples, had come out 4e-8 beyond it).
        h = h * (duration / h.sum()) if usable else h0
        provenance = _provenance(result, usable)
        spline = model.spline(h)
        if _exactly_feasible(spline, problem):
            return _finish(problem, spline, PlanStatus.OK, model.iterations, started,
                           f'fixed_time T={duration:g} s, '
                           f'{_describe_peaks(exact_peaks(spline, problem.limits))}',
                           **provenance)
        if not options.diagnose_infeasible:
            limit, joint, ratio = exact_peaks(spline, problem.limits).worst()
            return _finish(problem, spline, PlanStatus.INFEASIBLE, model.iterations, started,
                           f'infeasible at T={duration:g} s: the {limit} limit of '
                           f'{problem.joint_names[joint]} reaches {ratio:.3f} x its limit',
                           **provenance)
        return _infeasible_fixed_time(model, duration, h0, started, options)
    if problem.mode is Mode.MIN_TIME:
        h, result = _solve_min_time(model, options)
        if h is None:
            return _no_feasible_time(model, started)
        h = _on_servo_grid(model, h, options)
        spline = model.spline(h)
        how = f' ({result.message})' if REPAIRED in result.message else ''
        return _finish(problem, spline, PlanStatus.OK, model.iterations, started,
                       f'min_time T={h.sum():.6g} s, '
                       f'{_describe_peaks(exact_peaks(spline, problem.limits))}{how}',
                       min_feasible_time=float(h.sum()), **_provenance(result))
    h, result = _solve_time_jerk(model, options)
    if h is None:
        return _no_feasible_time(model, started)
    if _exactly_feasible(model.spline(h), problem):
        h = _on_servo_grid(model, h, options)
    spline = model.spline(h)
    status = PlanStatus.OK if _exactly_feasible(spline, problem) else PlanStatus.NOT_CONVERGED
    return _finish(problem, spline, status, model.iterations, started,
                   f'time_jerk T={h.sum():.6g} s (weights time {problem.weights.time:g}, '
                   f'jerk {problem.weights.jerk:g}), '
                   f'{_describe_peaks(exact_peaks(spline, problem.limits))}',
                   **_provenance(result))


def _scaled_to(intervals, duration) -> np.ndarray:
    """Return ``intervals`` (s) scaled to sum to ``duration``."""
    h0 = np.asarray(intervals, dtype=float)
    return h0 * duration / h0.sum()


def _at_least(intervals, duration, min_interval) -> np.ndarray:
    """Return ``intervals`` (s) raised to ``min_interval`` and scaled back to ``duration``."""
    h0 = np.maximum(intervals, min_interval)
    h0 *= duration / h0.sum()
    return h0


def _negligible_message(duration: float, jerk: float, peaks: Peaks) -> str:
    return (f'fixed_time T={duration:g} s at the start intervals, whose jerk integral '
            f'{jerk:.3g} is negligible, {_describe_peaks(peaks)}')


def unsampled_start_plan(problem: Problem, initial_intervals) -> Plan | None:
    """
    Return a fixed-time problem's start as its plan, unsampled, or None.

    The plan :func:`plan` makes from ``initial_intervals`` (s) where their jerk integral is
    negligible (:data:`NEGLIGIBLE_JERK`), verified on its exact peaks only (``samples``
    None): a part of a long path (:mod:`.parts`), whose joined plan is sampled and
    verified whole. On 60 100-pose requests at the 20 ms cycle (21 such parts each), the
    time of a request outside IPOPT 14.6 rather than 19.4 ms, where each part had been
    planned, sampled and verified like any other problem.
    """
    if _is_anchored(problem):
        return None
    started = time.perf_counter()
    duration = float(problem.execution_time)
    h0 = _at_least(_scaled_to(initial_intervals, duration), duration, problem.min_interval)
    start = solve_spline(problem.waypoints, h0, problem.boundary)
    negligible = _negligible_start(start, problem)
    if negligible is None:
        return None
    jerk, peaks = negligible
    return Plan(problem, PlanStatus.OK, start, jerk, peaks, None, 0,
                time.perf_counter() - started, _negligible_message(duration, jerk, peaks),
                solver='negligible_jerk', converged=True)


def _no_feasible_time(model, started):
    spline = model.spline(proportional_intervals(model.problem))
    return _finish(model.problem, spline, PlanStatus.INFEASIBLE, model.iterations, started,
                   'no feasible execution time found: the end velocities and accelerations '
                   'cannot be reconciled with the limits by stretching time', solver='start')


def evaluate(problem: Problem, intervals) -> Plan:
    """Evaluate the plan at given intervals without optimising (e.g. the paper's h)."""
    started = time.perf_counter()
    h = np.asarray(intervals, dtype=float)
    if h.shape != (problem.interval_count,) or np.any(h <= 0):
        raise ValueError(f'intervals: expected {problem.interval_count} positive values, '
                         f'got {h.tolist()}')
    spline = IntervalModel(problem).spline(h)
    peaks = exact_peaks(spline, problem.limits)
    if within_limits(peaks):
        return _finish(problem, spline, PlanStatus.OK, 0, started,
                       f'evaluated T={h.sum():g} s, {_describe_peaks(peaks)}',
                       solver='evaluated')
    limit, joint, ratio = peaks.worst()
    return _finish(problem, spline, PlanStatus.INFEASIBLE, 0, started,
                   f'evaluated T={h.sum():g} s: the {limit} limit of '
                   f'{problem.joint_names[joint]} is exceeded, {ratio:.3f} x the limit',
                   solver='evaluated')

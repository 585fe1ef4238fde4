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
Sequential quadratic programming over the intervals: a thin layer over scipy's SLSQP.

The algorithm (which objective, which rows) lives in :mod:`.planner`; this module only
caches the spline per iterate and adapts callables to ``scipy.optimize.minimize``.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
import time

import numpy as np
from scipy.optimize import Bounds, minimize

from . import full_space
from ..constraints import limit_ratio_jacobian, limit_ratios
from ..problem import Problem
from ..spline import KnotSpline, solve_spline, spline_sensitivity, SplineSensitivity


class IntervalModel:
    """
    Solves the spline for intervals h and keeps the last solution and its sensitivity.

    ``iterations`` counts the solver iterations of every solve run on the model (every
    phase and fallback of one plan), as each solve adds its own.

    ``limit_rows``: None, or a function called at the first :meth:`limit_ratios` that
    returns ``h -> (ratios, jacobian)``, the limit ratios in some order of their rows and
    their derivative by h (:func:`.dense_sqp.limit_rows`, compiled), or None; without one
    they come from the spline (:func:`.constraints.limit_ratios`).
    """

    def __init__(self, problem: Problem, limit_rows: Callable | None = None):
        self.problem = problem
        self._intervals = None
        self._spline = None
        self._sensitivity = None
        self._make_limit_rows = limit_rows
        self._limit_rows = None
        self._rows_at = (None, None, None)
        self.evaluations = 0
        self.iterations = 0

    def limit_ratios(self, intervals) -> np.ndarray:
        """Return every limit ratio at ``intervals`` (s), signed, in the rows' own order."""
        return self._rows(intervals, with_jacobian=False)[0]

    def limit_ratios_and_jacobian(self, intervals) -> tuple[np.ndarray, np.ndarray]:
        """Return the limit ratios at ``intervals`` (s) and their derivative, (rows, K)."""
        return self._rows(intervals, with_jacobian=True)

    def _rows(self, intervals, with_jacobian):
        h = np.asarray(intervals, dtype=float)
        if self._make_limit_rows is not None:
            self._limit_rows, self._make_limit_rows = self._make_limit_rows(), None
        if self._limit_rows is None:
            if not with_jacobian:
                return limit_ratios(self.spline(h), self.problem.limits), None
            spline, sensitivity = self.sensitivity(h)
            return (limit_ratios(spline, self.problem.limits),
                    limit_ratio_jacobian(spline, sensitivity, self.problem.limits))
        at, ratios, jacobian = self._rows_at
        if at is None or not np.array_equal(h, at):
            ratios, jacobian = self._limit_rows(h)
            self._rows_at = (h.copy(), ratios, jacobian)
        return ratios, jacobian

    def counted(self, result):
        """Add a solver result's iterations (negative: none) to :attr:`iterations`; return it."""
        self.iterations += max(result.iterations, 0)
        return result

    def spline(self, intervals) -> KnotSpline:
        self._update(intervals, with_sensitivity=False)
        return self._spline

    def sensitivity(self, intervals) -> tuple[KnotSpline, SplineSensitivity]:
        self._update(intervals, with_sensitivity=True)
        return self._spline, self._sensitivity

    def _update(self, intervals, with_sensitivity):
        h = np.asarray(intervals, dtype=float)
        if self._intervals is None or not np.array_equal(h, self._intervals):
            self._intervals = h.copy()
            self._spline = solve_spline(self.problem.waypoints, h, self.problem.boundary)
            self._sensitivity = None
            self.evaluations += 1
        if with_sensitivity and self._sensitivity is None:
            self._sensitivity = spline_sensitivity(self._spline, self.problem.boundary)


FORMULATIONS = ('auto', 'reduced', 'dense_sqp', 'full_space')


@dataclass(frozen=True)
class SolverOptions:
    """
    How SLSQP runs.

    Attributes
    ----------
    max_iterations : int
        Iteration cap of each SLSQP phase.
    tolerance : float
        SLSQP's ``ftol`` on the (scaled) objective.
    finite_differences : bool
        Ignore the exact gradients and let scipy difference the same model (the baseline
        of the benchmark).
    activation_rounds : int
        How often a solve may restart with the limit rows that became near-active.
    diagnose_infeasible : bool
        For an infeasible fixed-time request, also find the least achievable peak ratio and
        the minimum feasible T (two more solves).
    deadline : float or None
        A ``time.perf_counter()`` reading after which every SLSQP run stops at its latest
        iterate (and a run that starts later returns its start at once); the planner then
        verifies that iterate like any other, so a late answer is never an unverified one.
    fall_back : bool
        Whether a solver that fails hands over to the next of the policy's table
        (:mod:`.policy`), and IPOPT's verdict that a fixed T is locally infeasible is
        checked by SLSQP (up to :data:`.planner.INFEASIBILITY_CHECK_MAX_INTERVALS`
        intervals); False: the first solver's verified iterate, or the start intervals
        (a polish of intervals that already meet every limit; a part of a long path,
        merged with the next one instead).
    preempted : callable or None
        Returns True once the plan is no longer wanted (a newer request arrived): every
        solver stops at its next iteration, as past the deadline, and
        :func:`.planner.plan` raises :class:`Preempted` instead of returning a plan.
    formulation : str
        How a problem without anchoring is solved, in every mode: ``'reduced'`` (SLSQP
        over h, the rest of this module), ``'full_space'`` (IPOPT over h and the knot
        states, :mod:`.full_space`, with SLSQP as its fallback), ``'dense_sqp'`` (SQP
        with an exact Hessian over h, :mod:`.dense_sqp`, then full space, then SLSQP), or
        ``'auto'``: when casadi is installed, ``'dense_sqp'`` up to
        :data:`.dense_sqp.DENSE_MAX_INTERVALS` intervals and ``'full_space'`` beyond.
        Finite differences and anchoring always use SLSQP.
    compiled : bool
        Whether the dense SQP uses its compiled functions where they are in the cache
        (:mod:`.compiled`); the plan is the same either way, only its solve time differs.

    """

    max_iterations: int = 200
    tolerance: float = 1e-10
    finite_differences: bool = False
    activation_rounds: int = 8
    diagnose_infeasible: bool = True
    deadline: float | None = None
    formulation: str = 'auto'
    fall_back: bool = True
    preempted: Callable[[], bool] | None = None
    compiled: bool = True

    def __post_init__(self):
        if self.formulation not in FORMULATIONS:
            raise ValueError(f'formulation: expected one of {", ".join(FORMULATIONS)}, '
                             f'got {self.formulation!r}')
        if self.formulation in ('dense_sqp', 'full_space') and not full_space.available():
            raise ValueError(f'formulation: {self.formulation!r} needs casadi, which is not '
                             "installed; use 'auto' or 'reduced', or pip install casadi")

    def within(self, seconds: float) -> SolverOptions:
        """Return these options with a deadline ``seconds`` from now (or the earlier one)."""
        deadline = time.perf_counter() + seconds
        if self.deadline is not None:
            deadline = min(deadline, self.deadline)
        return replace(self, deadline=deadline)

    @property
    def should_stop(self) -> bool:
        """Whether the deadline has passed or the plan was preempted."""
        return (self.deadline is not None and time.perf_counter() > self.deadline) or (
            self.preempted is not None and self.preempted())


class Preempted(Exception):
    """A newer request preempted this plan (:attr:`SolverOptions.preempted`)."""


@dataclass(frozen=True)
class SqpResult:
    """
    Outcome of one solver run: the final iterate and how it ended.

    ``solver`` names the formulation that produced ``x``: ``'reduced'`` (SLSQP here), or
    ``'dense_sqp'`` or ``'full_space'`` for a casadi result in these terms.
    """

    x: np.ndarray
    converged: bool
    iterations: int
    message: str
    solver: str = 'reduced'


def minimize_sqp(objective, x0, lower_bounds, inequality=None, equality=None,
                 options: SolverOptions = SolverOptions()) -> SqpResult:
    """
    Minimise ``objective(x) -> (value, gradient)`` subject to rows >= 0 and == 0.

    ``inequality`` and ``equality`` are pairs (values(x), jacobian(x)). Past the options'
    deadline, returns the latest point the objective was evaluated at, not converged.
    """
    latest = [np.asarray(x0, dtype=float)]

    def timed(x):
        if options.should_stop:
            raise _OutOfTime
        latest[0] = np.array(x)
        return objective(x)

    constraints = []
    for kind, pair in (('ineq', inequality), ('eq', equality)):
        if pair is not None:
            constraint = {'type': kind, 'fun': pair[0]}
            if not options.finite_differences:
                constraint['jac'] = pair[1]
            constraints.append(constraint)
    if options.finite_differences:
        function, jac = (lambda x: timed(x)[0]), None
    else:
        function, jac = timed, True
    try:
        result = minimize(function, np.asarray(x0, dtype=float), jac=jac, method='SLSQP',
                          bounds=Bounds(lower_bounds, np.inf), constraints=constraints,
                          options={'maxiter': options.max_iterations,
                                   'ftol': options.tolerance})
    except _OutOfTime:
        return SqpResult(latest[0], False, 0, 'stopped at the deadline')
    return SqpResult(np.asarray(result.x), bool(result.success), int(result.nit),
                     str(result.message))


class _OutOfTime(Exception):
    """Raised inside an SLSQP run past the options' deadline, to stop it."""

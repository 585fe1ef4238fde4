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

"""The full-space IPOPT formulation solves the same problem as the reduced SLSQP (#6)."""
from dataclasses import replace
import itertools

from jerk_planner.config_files import config_path
from jerk_planner.core.constraints import exact_peaks, interior_velocity_extrema
from jerk_planner.core.planner import (evaluate, plan, PlanStatus, proportional_intervals,
                                       SOLVER_MARGIN)
from jerk_planner.core.planner_settings import PlannerSettings
from jerk_planner.core.poses import load_platform, roll_trajectory, ros_parameters
from jerk_planner.core.problem import Boundary, Limits, Mode, Problem
from jerk_planner.core.problem_file import load_problem, read_yaml
from jerk_planner.core.request import MotionState, plan_request
from jerk_planner.core.solvers import full_space
from jerk_planner.core.solvers.policy import for_parts
from jerk_planner.core.solvers.sqp import SolverOptions
from jerk_planner.core.spline import solve_spline
from jerk_planner.core.stewart import check_reachable
import numpy as np
import pytest
from support import assert_within_limits_on_samples, smooth_problem

REDUCED = SolverOptions(formulation='reduced')
FULL_SPACE = SolverOptions(formulation='full_space')


def full_space_plan(problem):
    """Return the full-space answer, evaluated (``plan`` falls back to SLSQP on a failure)."""
    start = proportional_intervals(problem, problem.execution_time)
    solved = full_space.solve_full_space(problem, solve_spline(
        problem.waypoints, start, problem.boundary), SOLVER_MARGIN)
    assert solved.converged, solved.message
    return evaluate(problem, solved.intervals)


@pytest.mark.parametrize('interval_count', [4, full_space.EXPAND_MAX_INTERVALS + 4])
def test_assembled_derivatives_match_finite_differences(interval_count):
    """The gradient, Jacobian and Hessian built from one interval's are the problem's own."""
    solver, _ = full_space._solver(interval_count, 2, 1e-10)
    f, g = solver.get_function('nlp_f'), solver.get_function('nlp_g')
    gradient, jacobian = solver.get_function('nlp_grad_f'), solver.get_function('nlp_jac_g')
    hessian = solver.get_function('nlp_hess_l')
    rng = np.random.default_rng(3)
    x = rng.uniform(0.5, 1.5, f.size1_in(0))
    p = rng.uniform(0.5, 1.5, f.size1_in(1))
    multipliers = rng.normal(size=g.size1_out(0))
    step = 1e-6
    shifts = np.eye(x.size) * step

    def lagrangian_gradient(point):
        return (0.7 * np.asarray(gradient(point, p)[1]).ravel()
                + np.asarray(jacobian(point, p)[1]).T @ multipliers)

    expected_gradient = [(float(f(x + d, p)) - float(f(x - d, p))) / (2 * step) for d in shifts]
    expected_jacobian = np.column_stack([np.asarray(g(x + d, p) - g(x - d, p)).ravel()
                                         / (2 * step) for d in shifts])
    expected_hessian = np.column_stack([(lagrangian_gradient(x + d) - lagrangian_gradient(x - d))
                                        / (2 * step) for d in shifts])
    np.testing.assert_allclose(np.asarray(gradient(x, p)[1]).ravel(), expected_gradient,
                               rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.asarray(jacobian(x, p)[1]), expected_jacobian, atol=1e-6)
    upper = np.asarray(hessian(x, p, 0.7, multipliers))
    np.testing.assert_allclose(np.triu(upper) + np.triu(upper, 1).T, expected_hessian,
                               atol=1e-5)


@pytest.mark.parametrize('point_count, time_factor, at_rest', [
    (4, 0.8, True), (12, 0.75, True), (12, 0.9, False), (45, 0.8, True), (45, 1.5, False)])
def test_both_formulations_reach_the_same_objective_within_the_limits(
        point_count, time_factor, at_rest):
    boundary = None if at_rest else Boundary(np.full(6, 0.3), np.full(6, -0.5),
                                             np.full(6, -0.2), np.zeros(6))
    problem = smooth_problem(point_count, time_factor, boundary=boundary)
    reduced = plan(problem, options=REDUCED)
    full = full_space_plan(problem)
    assert reduced.status is PlanStatus.OK and full.status is PlanStatus.OK
    assert full.objective == pytest.approx(reduced.objective, rel=1e-6)
    assert_within_limits_on_samples(full)
    np.testing.assert_allclose(full.spline.velocities[[0, -1]],
                               reduced.spline.velocities[[0, -1]], atol=1e-9)


def test_the_cases_with_active_limits_hold_them_exactly():
    """Where a limit is active, it is met to the solver margin, not by luck."""
    problem = smooth_problem(4, 0.8)
    full = full_space_plan(problem)
    assert full.feasible
    worst = exact_peaks(full.spline, problem.limits).ratios.max(axis=1)
    np.testing.assert_allclose(worst[1:], 1, atol=1e-6)


def test_a_velocity_limit_reached_inside_an_interval_holds_there():
    """The velocity extremum between knots (Eq. 17) is a constraint of its own."""
    problem = smooth_problem(6, 0.9, seed=1, limits=(0.3, 20.0, 200.0))
    reduced = plan(problem, options=REDUCED)
    full = full_space_plan(problem)
    assert full.feasible
    assert full.objective == pytest.approx(reduced.objective, rel=1e-6)
    inside = np.abs(interior_velocity_extrema(full.spline)).max(axis=0) / 0.3
    at_knots = np.abs(full.spline.velocities).max(axis=0) / 0.3
    assert inside.max() == pytest.approx(1, abs=1e-6) and at_knots.max() < 0.9
    assert_within_limits_on_samples(full)


def test_plan_in_full_space_matches_its_own_solver():
    problem = smooth_problem(45, 0.8)
    result = plan(problem, options=FULL_SPACE)
    assert result.feasible
    assert result.objective == pytest.approx(full_space_plan(problem).objective, rel=1e-9)


def test_past_its_deadline_the_start_is_returned_and_verified():
    problem = smooth_problem(45, 1.5)
    stopped = plan(problem, options=FULL_SPACE.within(0.0))
    assert stopped.feasible
    assert_within_limits_on_samples(stopped)
    assert stopped.objective >= plan(problem, options=FULL_SPACE).objective


def test_a_deadline_during_the_solve_stops_ipopt_and_is_not_kept():
    """The cached solver stops once asked to during its run, and only that run."""
    problem = smooth_problem(100, 0.8)
    start = solve_spline(problem.waypoints,
                         proportional_intervals(problem, problem.execution_time),
                         problem.boundary)
    unlimited = full_space.solve_full_space(problem, start, SOLVER_MARGIN)
    calls = itertools.count()
    stopped = full_space.solve_full_space(problem, start, SOLVER_MARGIN,
                                          should_stop=lambda: next(calls) >= 5)
    assert stopped.message == 'User_Requested_Stop' and not stopped.converged
    assert stopped.iterations < unlimited.iterations
    again = full_space.solve_full_space(problem, start, SOLVER_MARGIN)
    assert again.converged and again.iterations == unlimited.iterations


def test_every_iteration_cap_is_served_by_the_one_solver_of_its_size(monkeypatch):
    """
    A cap no prepared solver had (the minimum time's) built one inside its solve.

    The cap ends the solve where IPOPT's own ``max_iter`` does, at the same iterate.
    """
    problem = smooth_problem(6, 0.8)
    start = solve_spline(problem.waypoints,
                         proportional_intervals(problem, problem.execution_time),
                         problem.boundary)
    full_space.forget_solvers()
    full_space.prepare(problem.interval_count, problem.joint_count)
    unlimited = full_space.solve_full_space(problem, start, SOLVER_MARGIN)
    assert unlimited.converged and unlimited.iterations > 3
    capped = full_space.solve_full_space(problem, start, SOLVER_MARGIN,
                                         max_iterations=unlimited.iterations - 2)
    assert capped.message == full_space.OUT_OF_ITERATIONS and not capped.converged
    assert capped.iterations == unlimited.iterations - 2
    exact = full_space.solve_full_space(problem, start, SOLVER_MARGIN,
                                        max_iterations=unlimited.iterations)
    assert exact.converged and exact.iterations == unlimited.iterations
    assert full_space._solver.cache_info().currsize == 1
    monkeypatch.setattr(full_space, 'IPOPT_MAX_ITERATIONS', capped.iterations)
    full_space.forget_solvers()
    own = full_space.solve_full_space(problem, start, SOLVER_MARGIN)
    full_space.forget_solvers()
    assert own.message == capped.message and own.iterations == capped.iterations
    np.testing.assert_array_equal(own.intervals, capped.intervals)


def test_an_infeasible_time_is_reported_with_its_limit():
    result = plan(smooth_problem(4, 0.4), options=FULL_SPACE)
    assert result.status is PlanStatus.INFEASIBLE
    assert 'limit' in result.message and 'minimum feasible T' in result.message


def test_an_unknown_formulation_names_the_field():
    with pytest.raises(ValueError, match='formulation'):
        SolverOptions(formulation='dense')


def test_without_casadi_auto_falls_back_and_an_explicit_casadi_solver_is_refused(monkeypatch):
    problem = smooth_problem(6, 1.5)
    with_casadi = plan(problem)
    monkeypatch.setattr(full_space, 'available', lambda: False)
    for formulation in ('dense_sqp', 'full_space'):
        with pytest.raises(ValueError, match=f"formulation: '{formulation}' needs casadi"):
            SolverOptions(formulation=formulation)
    without = plan(problem)
    assert without.feasible
    assert without.objective == pytest.approx(with_casadi.objective, rel=1e-6)


@pytest.mark.parametrize('point_count, at_rest', [(4, True), (10, True), (10, False)])
def test_minimum_time_in_full_space_matches_the_reduced_solver(point_count, at_rest):
    boundary = None if at_rest else Boundary(np.full(6, 0.3), np.full(6, -0.5),
                                             np.full(6, -0.2), np.zeros(6))
    problem = replace(smooth_problem(point_count, 1.0, boundary=boundary),
                      mode=Mode.MIN_TIME, execution_time=None)
    full, reduced = plan(problem, options=FULL_SPACE), plan(problem, options=REDUCED)
    assert full.feasible and reduced.feasible
    assert full.execution_time == pytest.approx(reduced.execution_time, rel=1e-6)
    assert exact_peaks(full.spline, problem.limits).ratios.max() > 0.99
    assert_within_limits_on_samples(full)


def test_time_jerk_in_full_space_reaches_the_reduced_trade_off():
    problem = replace(smooth_problem(10, 1.0), mode=Mode.TIME_JERK, execution_time=None)
    weights = problem.weights

    def cost(result):
        return weights.time * result.execution_time + weights.jerk * result.objective

    full, reduced = plan(problem, options=FULL_SPACE), plan(problem, options=REDUCED)
    assert full.feasible and reduced.feasible
    assert cost(full) == pytest.approx(cost(reduced), rel=1e-6)
    assert_within_limits_on_samples(full)


#: A start in motion, braking hard (2.7 of 3 m/s^2): no time scaling of the proportional
#: shape meets the limits (the first interval must stay short), so the reduced solver,
#: which needs a feasible start, finds no minimum time; IPOPT needs none.
BRAKING = Problem(np.array([[0.026], [0.0014], [0.0026], [0.0035], [0.0037]]),
                  Limits([0.385], [3.0], [40.0]), mode=Mode.MIN_TIME,
                  boundary=Boundary([-0.035], [-2.7], [0.0], [0.0]))


def test_a_minimum_time_is_found_where_time_scaling_finds_no_feasible_start():
    reduced = plan(BRAKING, options=REDUCED)
    assert reduced.status is PlanStatus.INFEASIBLE and 'no feasible' in reduced.message
    full = plan(BRAKING)
    assert full.feasible, full.message
    assert 0.2 < full.execution_time < 0.5
    assert_within_limits_on_samples(full)
    np.testing.assert_allclose(full.samples.accelerations[0], [-2.7], atol=1e-9)


def test_extend_time_plans_a_short_request_at_its_minimum_time():
    """A 20 ms cycle cannot brake in time: the plan is extended to the minimum feasible T."""
    settings = PlannerSettings.from_parameters({
        'joint_names': ['a'], 'limits.velocity': [0.385], 'limits.acceleration': [3.0],
        'limits.jerk': [40.0], 'on_infeasible': 'extend_time'})
    start = MotionState(BRAKING.waypoints[0], BRAKING.boundary.start_velocity,
                        BRAKING.boundary.start_acceleration)
    result = plan_request(settings, BRAKING.waypoints[1:], start=start, cycle=0.02)
    fastest = plan(BRAKING)
    assert result.feasible, result.message
    assert result.message.startswith('extended T from 0.08 s to ')
    assert result.min_feasible_time == pytest.approx(fastest.execution_time, rel=1e-6)
    assert fastest.execution_time <= result.execution_time < fastest.execution_time + 1e-3
    assert_within_limits_on_samples(result)


def test_an_extended_request_counts_the_iterations_of_every_solve(monkeypatch):
    """The minimum time, the fixed T and any polish: the node reports them as one request."""
    from jerk_planner.core import request
    settings = PlannerSettings.from_parameters({
        'joint_names': ['a'], 'limits.velocity': [0.385], 'limits.acceleration': [3.0],
        'limits.jerk': [40.0], 'on_infeasible': 'extend_time'})
    start = MotionState(BRAKING.waypoints[0], BRAKING.boundary.start_velocity,
                        BRAKING.boundary.start_acceleration)
    solves = []

    def counted(*args, **kwargs):
        solves.append(plan(*args, **kwargs))
        caps.append(kwargs['options'].max_iterations)
        return solves[-1]
    caps = []
    monkeypatch.setattr(request, 'plan', counted)
    result = plan_request(settings, BRAKING.waypoints[1:], start=start, cycle=0.02)
    assert result.feasible and result.message.startswith('extended T')
    assert len(solves) >= 2 and solves[0].iterations > 0
    assert result.iterations == sum(solve.iterations for solve in solves)
    # At the minimum T itself the jerk integral is only polished, within its cap.
    assert result.execution_time == solves[0].execution_time
    assert caps[-1] == request.POLISH_ITERATIONS


def test_ipopt_finds_a_part_that_cannot_meet_its_junctions_infeasible_soon(monkeypatch):
    """With expect_infeasible_problem, in about half the iterations (the part is merged)."""
    from pathlib import Path
    problem = load_problem(Path(__file__).parent / 'data' / 'infeasible_part.yaml')
    start = np.array([0.0017529438143450982, 0.0017529438143450982, 0.003153846038381314,
                      0.003153846038381314, 0.001576923019190657, 0.001576923019190657])
    options = for_parts(SolverOptions())
    found = plan(problem, initial_intervals=start, options=options)
    assert found.status is PlanStatus.INFEASIBLE
    try:
        monkeypatch.setattr(full_space, 'IPOPT_OPTIONS', {})
        full_space._solver.cache_clear()
        plain = plan(problem, initial_intervals=start, options=options)
    finally:
        monkeypatch.undo()
        full_space._solver.cache_clear()
    assert plain.status is PlanStatus.INFEASIBLE
    print(f'IPOPT found the part infeasible in {found.iterations} iterations, '
          f'{plain.iterations} without expect_infeasible_problem')
    assert found.iterations < 0.7 * plain.iterations


def test_a_long_path_is_solved_to_its_optimum_not_to_ipopts_acceptable_level():
    """Solved again from its own answer, the 201-pose roll finds no lower jerk integral."""
    geometry = load_platform(config_path('stewart_platform.yaml'))
    _, positions, quaternions = roll_trajectory(geometry)
    problem = Problem(check_reachable(geometry, positions, quaternions),
                      Limits(np.full(6, 0.385), np.full(6, 3.0), np.full(6, 40.0)),
                      execution_time=4.0)
    first = plan(problem)
    again = plan(problem, initial_intervals=first.spline.intervals)
    assert first.feasible and again.feasible
    assert again.objective >= first.objective * (1 - 1e-6)


def test_parts_from_their_nominal_times_are_no_worse_than_slsqps_on_the_paper_roll():
    """The default's parts (IPOPT, its infeasibility verdicts trusted) against SLSQP's."""
    params = config_path('stewart_platform.yaml')
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(params)))
    geometry = load_platform(params)
    _, positions, quaternions = roll_trajectory(geometry)
    strokes = check_reachable(geometry, positions, quaternions)
    default = plan_request(settings, strokes, cycle=0.02)
    reduced = plan_request(settings, strokes, cycle=0.02, options=REDUCED)
    assert default.feasible and reduced.feasible
    assert default.objective <= reduced.objective * (1 + 1e-6)
    assert default.max_retiming == pytest.approx(reduced.max_retiming, abs=1e-6)


def test_a_minimum_time_ipopt_misses_from_the_scaled_shape_is_tried_from_a_feasible_start(
        monkeypatch):
    """When the first IPOPT run fails, the second starts where every limit holds."""
    starts = []
    solve = full_space.solve_full_space

    def failing_first(problem, start, *args, **kwargs):
        starts.append(start.intervals.copy())
        result = solve(problem, start, *args, **kwargs)
        if len(starts) == 1:
            return replace(result, converged=False, message='Maximum_Iterations_Exceeded')
        return result

    monkeypatch.setattr(full_space, 'solve_full_space', failing_first)
    moving = Boundary(np.full(6, 0.3), np.full(6, -0.5), np.full(6, -0.2), np.zeros(6))
    problem = replace(smooth_problem(4, 1.0, boundary=moving), mode=Mode.MIN_TIME,
                      execution_time=None)
    result = plan(problem, options=FULL_SPACE)
    assert result.feasible and len(starts) == 2

    def feasible(intervals):
        return evaluate(replace(problem, mode=Mode.FIXED_TIME,
                                execution_time=intervals.sum()), intervals).feasible

    assert not feasible(starts[0]) and feasible(starts[1])
    monkeypatch.undo()
    assert result.execution_time == pytest.approx(plan(problem).execution_time, rel=1e-6)

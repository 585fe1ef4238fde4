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

"""The dense SQP (reduced problem, exact Hessian) solves the same problem as the others (#6)."""
from dataclasses import replace
from pathlib import Path

from jerk_planner.config_files import config_path
from jerk_planner.core.constraints import exact_peaks, limit_ratio_jacobian, limit_ratios
from jerk_planner.core.planner import (compile_solvers, minimum_time_intervals, plan,
                                       PlanStatus, prepare_solvers, proportional_intervals,
                                       scaled_feasible_time, SOLVER_MARGIN,
                                       STATIONARITY_TOLERANCE)
from jerk_planner.core.problem import Boundary
from jerk_planner.core.problem_file import load_problem
from jerk_planner.core.solvers import compiled as compiled_module, dense_sqp, full_space, vertex
from jerk_planner.core.solvers.policy import MIN_TIME_DENSE_ITERATIONS
from jerk_planner.core.solvers.sqp import IntervalModel, SolverOptions
from jerk_planner.core.spline import solve_spline, spline_sensitivity
import numpy as np
import pytest
from support import assert_within_limits_on_samples, smooth_problem

REDUCED = SolverOptions(formulation='reduced')
FULL_SPACE = SolverOptions(formulation='full_space')
DENSE = SolverOptions(formulation='dense_sqp')
MOVING = Boundary(np.full(6, 0.3), np.full(6, -0.5), np.full(6, -0.2), np.zeros(6))


@pytest.mark.parametrize('skew', [1.0, 8.0, 1 / 8])
def test_the_symbolic_spline_is_the_lapack_one(skew):
    """Thomas without pivoting, also where h_0 is 8x its neighbour (not diagonally dominant)."""
    import casadi as ca
    rng = np.random.default_rng(3)
    waypoints = rng.normal(size=(6, 3))
    boundary = Boundary(*(rng.normal(size=3) for _ in range(4)))
    intervals = rng.uniform(0.5, 1.5, 7)
    intervals[0] *= skew
    h = ca.SX.sym('h', 7)
    rows = [ca.DM(row[None, :]) for row in (
        boundary.start_velocity, boundary.start_acceleration, boundary.end_velocity,
        boundary.end_acceleration)]
    positions, accelerations = dense_sqp._spline_expressions(h, ca.DM(waypoints), rows)
    symbolic = ca.Function('spline', [h], [positions, accelerations])(intervals)
    spline = solve_spline(waypoints, intervals, boundary)
    np.testing.assert_allclose(np.asarray(symbolic[0]), spline.positions, rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(np.asarray(symbolic[1]), spline.accelerations, rtol=1e-10,
                               atol=1e-10)


@pytest.mark.parametrize('compiled', [False, True])
def test_the_sqps_limit_rows_are_the_splines_in_another_order(compiled, tmp_path, monkeypatch):
    """The vertex repair's rows and Jacobian (the SQP's functions) are the numpy ones."""
    monkeypatch.setenv(compiled_module.CACHE_VARIABLE, str(tmp_path))
    problem = replace(smooth_problem(3, 1.0, joint_count=2), boundary=Boundary(
        np.array([0.3, -0.2]), np.array([-0.5, 0.4]), np.array([0.1, 0.0]), np.zeros(2)))
    dense_sqp.forget_solvers()
    if compiled:
        compile_solvers(problem.joint_count, [problem.interval_count])
    # Never a solver built for the rows alone: none before the SQP's own.
    assert dense_sqp.limit_rows(problem, use_compiled=compiled) is None
    dense_sqp.prepare(problem.interval_count, problem.joint_count, use_compiled=compiled)
    intervals = np.random.default_rng(5).uniform(0.1, 0.4, problem.interval_count)
    rows = dense_sqp.limit_rows(problem, use_compiled=compiled)
    # The buffer points at its arrays: freed, their memory would be taken by these.
    taken = [np.full(size, 7.0) for size in range(1, 400) for _ in range(3)]
    ratios, jacobian = rows(intervals)
    dense_sqp.forget_solvers()
    assert taken[-1][0] == 7.0
    spline = solve_spline(problem.waypoints, intervals, problem.boundary)
    expected = limit_ratios(spline, problem.limits)
    expected_jacobian = limit_ratio_jacobian(
        spline, spline_sensitivity(spline, problem.boundary), problem.limits)
    order, expected_order = np.argsort(ratios), np.argsort(expected)
    np.testing.assert_allclose(ratios[order], expected[expected_order], rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose(jacobian[order], expected_jacobian[expected_order],
                               rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize('point_count, time_factor, boundary', [
    (3, 1.0, None), (4, 0.8, None), (8, 1.3, MOVING), (12, 0.9, MOVING), (15, 1.0, None)])
def test_the_dense_sqp_reaches_the_objective_of_slsqp_and_ipopt(point_count, time_factor,
                                                                boundary):
    problem = smooth_problem(point_count, time_factor, boundary=boundary)
    h0 = proportional_intervals(problem, problem.execution_time)
    dense = dense_sqp.solve_dense(
        problem, solve_spline(problem.waypoints, h0, problem.boundary), SOLVER_MARGIN)
    assert dense.converged, dense.message
    result = plan(problem, options=DENSE)
    np.testing.assert_allclose(result.spline.intervals, dense.intervals)
    assert result.status is PlanStatus.OK
    assert_within_limits_on_samples(result)
    for other in (plan(problem, options=REDUCED), plan(problem, options=FULL_SPACE)):
        assert other.status is PlanStatus.OK
        assert result.objective == pytest.approx(other.objective, rel=1e-6)


def test_the_paper_case_a_converges_in_a_few_iterations():
    """
    Exact second derivatives: 6-7 SQP iterations where IPOPT takes 13.

    From the proportional shape: by default, T = 9.1 s being near its minimum (8.92 s), a
    dense minimum time starts the solve, and the plan counts its iterations too.
    """
    problem = load_problem(config_path('gasparetto_6dof.yaml'))
    result = plan(problem, initial_intervals=proportional_intervals(problem, 9.1))
    assert result.status is PlanStatus.OK and result.iterations <= 10
    assert result.objective == pytest.approx(plan(problem, options=FULL_SPACE).objective,
                                             rel=1e-9)


def test_a_failed_dense_solve_falls_back_to_ipopt(monkeypatch):
    problem = smooth_problem(6, 1.0)
    calls = []
    solve_full_space = full_space.solve_full_space

    def failing(problem, start, *args, **kwargs):
        return full_space.NlpResult(start.intervals, False, -1, 'QP failed')

    def counted(*args, **kwargs):
        calls.append(1)
        return solve_full_space(*args, **kwargs)

    monkeypatch.setattr(dense_sqp, 'solve_dense', failing)
    monkeypatch.setattr(full_space, 'solve_full_space', counted)
    result = plan(problem)
    assert result.status is PlanStatus.OK and calls
    monkeypatch.undo()
    assert result.objective == pytest.approx(plan(problem).objective, rel=1e-6)


def test_a_failed_qp_reads_the_same_on_a_solvers_first_solve_and_later(monkeypatch):
    """Recorded request 11's second SQP run ends in a failed QP after one iteration."""
    problem = load_problem(Path(__file__).parent / 'data' / 'node_requests' /
                           'request_011.yaml')
    runs = []
    solve_dense = dense_sqp.solve_dense

    def recorded(*args, **kwargs):
        result = solve_dense(*args, **kwargs)
        runs[-1].append((result.iterations, result.message))
        return result

    monkeypatch.setattr(dense_sqp, 'solve_dense', recorded)
    dense_sqp.forget_solvers()
    for _ in range(2):
        runs.append([])
        plan(problem)
    assert runs[0] == runs[1]
    assert (1, dense_sqp.QP_FAILED) in runs[0]


def test_the_minimum_time_stops_where_its_step_vanishes(monkeypatch):
    """Recorded request 149: at its vertex the SQP went on in steps of 1e-9 s (23 in all)."""
    problem = load_problem(Path(__file__).parent / 'data' / 'node_requests' /
                           'request_149.yaml')
    results = []
    for step in (dense_sqp.MIN_TIME_STEP_SIZE, 1e-10):
        monkeypatch.setattr(dense_sqp, 'MIN_TIME_STEP_SIZE', step)
        dense_sqp.forget_solvers()
        results.append(plan(problem))
    dense_sqp.forget_solvers()
    assert results[0].iterations <= 12 < 20 <= results[1].iterations
    assert results[0].execution_time == pytest.approx(results[1].execution_time, abs=1e-12)
    assert results[0].status is PlanStatus.OK


def _built_solvers():
    return (dense_sqp._interpreted.cache_info().currsize,
            {key: id(solver) for key, solver in dense_sqp._loaded.items()},
            full_space._solver.cache_info().currsize)


@pytest.mark.parametrize('compiled', [False, True])
def test_prepared_solvers_are_the_ones_a_plan_then_uses(compiled, tmp_path, monkeypatch):
    """The node builds (or loads) them at start-up, so that no request waits for a build."""
    monkeypatch.setenv(compiled_module.CACHE_VARIABLE, str(tmp_path))
    problem = smooth_problem(2, 1.0, joint_count=2)
    count = problem.interval_count
    dense_sqp.forget_solvers()
    full_space.forget_solvers()
    if compiled:
        assert compile_solvers(problem.joint_count, [count]) == {count: compiled_module.COMPILED}
    prepare_solvers(problem.joint_count, [problem.interval_count])
    built = _built_solvers()
    # One solver of each iteration cap (fixed time, and the minimum time's two runs) for T
    # fixed and for T free.
    caps = 2 * len({dense_sqp.MAX_ITERATIONS, *MIN_TIME_DENSE_ITERATIONS})
    assert built[0] == (not compiled) * caps and len(built[1]) == compiled * caps
    assert built[2] == 1
    assert plan(problem).status is PlanStatus.OK
    assert _built_solvers() == built
    dense_sqp.forget_solvers()


def test_a_minimum_time_whose_step_vanished_at_a_vertex_is_kept_for_its_stationarity():
    """Recorded node request 10: the SQP stalls on its nearly parallel jerk rows, at its T."""
    problem = load_problem(Path(__file__).parent / 'data' / 'node_requests' /
                           'request_010.yaml')
    model = IntervalModel(problem)
    shape = proportional_intervals(problem)
    start = shape * scaled_feasible_time(problem, shape) / 2
    result = dense_sqp.solve_dense(problem, model.spline(start), SOLVER_MARGIN,
                                   jerk_weight=0.0, time_weight=1.0)
    assert result.message == dense_sqp.STALLED and not result.converged
    ratios = exact_peaks(model.spline(result.intervals), problem.limits).ratios.max()
    assert 1 - 1e-6 < ratios <= 1.0
    assert vertex.stationarity(model, result.intervals) <= STATIONARITY_TOLERANCE
    ipopt = plan(problem, options=FULL_SPACE)
    assert result.intervals.sum() == pytest.approx(ipopt.execution_time, abs=problem.servo_period)
    planned = plan(problem)
    assert planned.solver == 'dense_sqp' and planned.converged
    assert planned.execution_time <= ipopt.execution_time + problem.servo_period * (1 + 1e-9)


def test_an_unconverged_minimum_time_is_moved_onto_its_active_rows_at_ipopts_t():
    """The SQP crawls at the vertex; its iterate, moved onto the active rows, is a KKT point."""
    problem = load_problem(Path(__file__).parent / 'data' / 'crawling_minimum_time.yaml')
    model = IntervalModel(problem)
    shape = proportional_intervals(problem)
    start = shape * scaled_feasible_time(problem, shape) / 2
    result = dense_sqp.solve_dense(problem, model.spline(start), SOLVER_MARGIN,
                                   jerk_weight=0.0, time_weight=1.0)
    assert not result.converged
    assert not exact_peaks(model.spline(result.intervals), problem.limits).ratios.max() <= 1
    moved = vertex.onto_active_rows(model, result.intervals, SOLVER_MARGIN)
    assert exact_peaks(model.spline(moved), problem.limits).ratios.max() <= 1.0
    assert vertex.stationarity(model, moved) < STATIONARITY_TOLERANCE
    ipopt = minimum_time_intervals(problem, FULL_SPACE)
    assert vertex.stationarity(model, ipopt) < 1e-4
    assert moved.sum() == pytest.approx(ipopt.sum(), rel=1e-3)
    # Not a KKT point: the feasible start, far above the minimum.
    assert vertex.stationarity(model, start * 2) > 0.5
    planned = plan(problem)
    assert planned.solver == 'dense_sqp' and planned.converged
    assert planned.execution_time <= ipopt.sum() + problem.servo_period * (1 + 1e-9)
    assert 'kept on its active limit rows (KKT residual' in planned.message


def test_a_minimum_time_left_a_little_beyond_a_limit_is_stretched_within_it():
    """
    The iterate moved onto its active rows is a KKT point 7e-5 beyond a limit.

    It had gone to IPOPT (70 ms); stretched in time and moved back onto its rows, it is the
    minimum time, a limit active.
    """
    problem = load_problem(Path(__file__).parent / 'data' / 'minimum_time_beyond_limit.yaml')
    model = IntervalModel(problem)
    shape = proportional_intervals(problem)
    start = shape * scaled_feasible_time(problem, shape) / 2
    start[0] = max(start[0] * 0.03, problem.min_interval)
    result = dense_sqp.solve_dense(problem, model.spline(start), SOLVER_MARGIN,
                                   max_iterations=MIN_TIME_DENSE_ITERATIONS[0],
                                   jerk_weight=0.0, time_weight=1.0)
    assert not result.converged
    moved = vertex.onto_active_rows(model, result.intervals, SOLVER_MARGIN)
    assert vertex.stationarity(model, moved) < STATIONARITY_TOLERANCE
    assert 1.0 < exact_peaks(model.spline(moved), problem.limits).ratios.max() < 1.0001
    stretched = vertex.stretched_within_limits(model, moved, SOLVER_MARGIN)
    worst = exact_peaks(model.spline(stretched), problem.limits).ratios.max()
    assert 1 - 1e-6 < worst <= 1.0
    assert moved.sum() <= stretched.sum() <= moved.sum() * (1 + vertex.STRETCH_BAND)
    # Beyond the band, no stretch.
    assert vertex.stretched_within_limits(model, moved * 0.9, SOLVER_MARGIN) is None
    ipopt = minimum_time_intervals(problem, FULL_SPACE)
    assert stretched.sum() == pytest.approx(ipopt.sum(), rel=1e-4)
    planned = plan(problem)
    assert planned.solver == 'dense_sqp' and planned.converged
    assert 'stretched by' in planned.message
    assert planned.execution_time <= ipopt.sum() + problem.servo_period * (1 + 1e-9)
    assert_within_limits_on_samples(planned)


def test_a_minimum_time_whose_stretch_breaks_a_limit_is_solved_on_the_servo_grid(monkeypatch):
    """
    A KKT point 1.4e-4 beyond a jerk limit, which stretching in time takes beyond another.

    The moving start plays out longer when the first intervals stretch. The jerk optimum
    at the next servo period meets every limit; without it, IPOPT had run (45 ms).
    """
    problem = load_problem(Path(__file__).parent / 'data'
                           / 'minimum_time_stretch_breaks_a_limit.yaml')
    model = IntervalModel(problem)
    shape = proportional_intervals(problem)
    iterate = shape * scaled_feasible_time(problem, shape) / 2
    iterate[0] = max(iterate[0] * 0.03, problem.min_interval)
    for cap in MIN_TIME_DENSE_ITERATIONS:
        result = dense_sqp.solve_dense(problem, model.spline(iterate), SOLVER_MARGIN,
                                       max_iterations=cap, jerk_weight=0.0, time_weight=1.0)
        iterate = np.maximum(result.intervals, problem.min_interval)
    assert not result.converged
    moved = vertex.onto_active_rows(model, result.intervals, SOLVER_MARGIN)
    assert vertex.stationarity(model, moved) < STATIONARITY_TOLERANCE
    assert 1.0 < exact_peaks(model.spline(moved), problem.limits).ratios.max() < 1.001
    assert vertex.stretched_within_limits(model, moved, SOLVER_MARGIN) is None
    ipopt = minimum_time_intervals(problem, FULL_SPACE)
    solve_full_space = full_space.solve_full_space
    ipopt_runs = []
    monkeypatch.setattr(full_space, 'solve_full_space', lambda *args, **kwargs: (
        ipopt_runs.append(args), solve_full_space(*args, **kwargs))[1])
    planned = plan(problem)
    assert ipopt_runs == []
    assert planned.solver == 'dense_sqp' and planned.converged
    assert 'towards the jerk optimum on the servo grid' in planned.message
    assert ipopt.sum() <= planned.execution_time <= ipopt.sum() + problem.servo_period
    assert_within_limits_on_samples(planned)
    # Before the servo grid, a minimum time: a limit active.
    fastest = minimum_time_intervals(problem)
    assert 1 - 1e-6 < exact_peaks(model.spline(fastest), problem.limits).ratios.max() <= 1.0
    assert fastest.sum() <= ipopt.sum() * (1 + 1e-3)


def test_the_servo_grid_repair_of_a_kkt_point_runs_neither_ipopt_nor_slsqp(monkeypatch):
    """
    The dense SQP does not find the jerk optimum at the next servo period here.

    With IPOPT (locally infeasible) and SLSQP after it, the repair had taken 0.37 s; the
    SQP runs on instead, as without the repair.
    """
    from jerk_planner.core import planner
    problem = load_problem(Path(__file__).parent / 'data'
                           / 'minimum_time_grid_repair_fails.yaml')
    ipopt = minimum_time_intervals(problem, FULL_SPACE)
    fallbacks = []
    solve_full_space, minimize_sqp = full_space.solve_full_space, planner.minimize_sqp
    monkeypatch.setattr(full_space, 'solve_full_space', lambda *args, **kwargs: (
        fallbacks.append('full_space'), solve_full_space(*args, **kwargs))[1])
    monkeypatch.setattr(planner, 'minimize_sqp', lambda *args, **kwargs: (
        fallbacks.append('reduced'), minimize_sqp(*args, **kwargs))[1])
    planned = plan(problem)
    assert fallbacks == []
    assert planned.solver == 'dense_sqp' and planned.converged
    assert ipopt.sum() <= planned.execution_time <= ipopt.sum() + problem.servo_period
    assert_within_limits_on_samples(planned)


def test_a_minimum_time_reaches_the_servo_grid_by_splitting_the_time_about_a_virtual_knot(
        monkeypatch):
    """
    Every simple stretch onto the grid breaks a limit, and the dense SQP fails there.

    The extra time shared anew by the last two intervals meets every limit; without the
    split, IPOPT ran for the jerk optimum at the grid's T.
    """
    problem = load_problem(Path(__file__).parent / 'data'
                           / 'minimum_time_grid_by_virtual_split.yaml')
    solve_full_space = full_space.solve_full_space
    fixed_time_runs = []

    def counted(problem, start, margin, jerk_weight=1.0, time_weight=0.0, **kwargs):
        fixed_time_runs.append(time_weight == 0)
        return solve_full_space(problem, start, margin, jerk_weight, time_weight, **kwargs)
    monkeypatch.setattr(full_space, 'solve_full_space', counted)
    planned = plan(problem)
    assert planned.feasible and not any(fixed_time_runs)
    grid = round(planned.execution_time / problem.servo_period) * problem.servo_period
    assert abs(planned.spline.intervals.sum() - grid) <= 1e-15
    assert_within_limits_on_samples(planned)
    monkeypatch.setattr(vertex, 'split_at_virtual_knot',
                        lambda model, intervals, duration, first: intervals)
    unsplit = plan(problem)
    assert any(fixed_time_runs)
    assert unsplit.execution_time == pytest.approx(planned.execution_time, abs=1e-12)


def test_a_fixed_time_the_dense_sqp_fails_is_solved_again_with_its_variables_scaled(
        monkeypatch):
    """Recorded request 154 at 1.02 x its minimum T: IPOPT had run (22 iterations)."""
    problem = load_problem(Path(__file__).parent / 'data' / 'fixed_time_scaled_retry.yaml')
    ipopt = plan(problem, options=FULL_SPACE)
    solve_dense, solve_full_space = dense_sqp.solve_dense, full_space.solve_full_space
    runs = []

    def counted_dense(*args, **kwargs):
        runs.append('scaled' if kwargs.get('scaled') else 'dense')
        return solve_dense(*args, **kwargs)
    monkeypatch.setattr(dense_sqp, 'solve_dense', counted_dense)
    monkeypatch.setattr(full_space, 'solve_full_space', lambda *args, **kwargs: (
        runs.append('ipopt'), solve_full_space(*args, **kwargs))[1])
    planned = plan(problem)
    assert planned.solver == 'dense_sqp' and planned.converged
    assert runs[-2:] == ['dense', 'scaled'] and 'ipopt' not in runs
    assert planned.objective == pytest.approx(ipopt.objective, rel=1e-6)
    assert_within_limits_on_samples(planned)

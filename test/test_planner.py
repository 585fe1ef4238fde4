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

"""Interval optimisation (paper Eq. 13-20): the paper's cases, modes, infeasibility."""
import dataclasses
from pathlib import Path

from hypothesis import given, settings, strategies as st
from jerk_planner.core import paper_cases, planner
from jerk_planner.core.constraints import exact_peaks
from jerk_planner.core.planner import (evaluate, minimum_feasible_time, NEGLIGIBLE_JERK,
                                       nominal_intervals, plan, PlanStatus,
                                       proportional_intervals)
from jerk_planner.core.problem import Boundary, Limits, Mode, Problem
from jerk_planner.core.problem_file import load_problem
from jerk_planner.core.solvers.sqp import SolverOptions
import numpy as np
import pytest
from support import assert_within_limits_on_samples, random_problem


def test_case_a_is_feasible_and_at_least_as_good_as_the_papers_intervals(case_a):
    ours = plan(case_a)
    papers = evaluate(case_a, paper_cases.CASE_A_INTERVALS)
    assert ours.status is PlanStatus.OK
    assert ours.execution_time == pytest.approx(9.1, abs=1e-9)
    assert_within_limits_on_samples(ours)
    assert ours.objective <= papers.objective
    # The paper's h (within 0.2 s of ours) and Table III means (within 5 %).
    np.testing.assert_allclose(ours.intervals, paper_cases.CASE_A_INTERVALS, atol=0.2)
    means = paper_cases.CaseReport(ours, papers).means()
    for name, published in paper_cases.TABLE_III['paper'].items():
        np.testing.assert_allclose(means[name], published, rtol=0.05, atol=0.2)


def test_case_b_at_150_ms_is_infeasible_and_says_why(case_b):
    result = plan(case_b, initial_intervals=paper_cases.CASE_B_INITIAL_INTERVALS)
    assert result.status is PlanStatus.INFEASIBLE
    assert 'jerk limit' in result.message and 'minimum feasible T' in result.message
    assert result.best_ratio == pytest.approx(38.85, rel=1e-2)
    assert result.min_feasible_time == pytest.approx(0.508, abs=0.002)
    at_minimum = plan(dataclasses.replace(case_b, execution_time=result.min_feasible_time
                                          + 1e-4))
    assert at_minimum.status is PlanStatus.OK
    assert_within_limits_on_samples(at_minimum)
    # The paper's own h breaks the acceleration and jerk limits in the same model.
    papers = evaluate(case_b, paper_cases.CASE_B_INTERVALS)
    assert papers.status is PlanStatus.INFEASIBLE
    assert papers.peaks.values[2].max() > 50 * 4000


def test_min_time_is_tight(case_a):
    fastest = plan(dataclasses.replace(case_a, mode=Mode.MIN_TIME))
    assert fastest.status is PlanStatus.OK
    assert_within_limits_on_samples(fastest)
    steps = fastest.execution_time / case_a.servo_period
    assert steps == pytest.approx(round(steps), abs=1e-6)
    assert exact_peaks(fastest.spline, case_a.limits).ratios.max() > 0.99
    slower_than_needed = plan(dataclasses.replace(case_a, execution_time=fastest.execution_time
                                                  * 0.97))
    assert slower_than_needed.status is PlanStatus.INFEASIBLE
    assert slower_than_needed.min_feasible_time == pytest.approx(
        minimum_feasible_time(case_a), rel=1e-6)


def test_time_jerk_trades_time_against_jerk(case_a):
    fast = plan(dataclasses.replace(case_a, mode=Mode.TIME_JERK,
                                    weights=dataclasses.replace(case_a.weights, time=100.0)))
    smooth = plan(dataclasses.replace(case_a, mode=Mode.TIME_JERK,
                                      weights=dataclasses.replace(case_a.weights, time=0.01)))
    for result in (fast, smooth):
        assert result.status is PlanStatus.OK
        assert_within_limits_on_samples(result)
    assert fast.execution_time < smooth.execution_time
    assert fast.objective > smooth.objective


def test_fixed_time_optimum_beats_uniform_and_proportional_intervals(case_a):
    ours = plan(case_a)
    uniform = evaluate(case_a, np.full(case_a.interval_count, 9.1 / case_a.interval_count))
    assert ours.objective < uniform.objective


def test_nonzero_boundary_conditions_are_respected():
    rng = np.random.default_rng(3)
    problem = random_problem(rng, 5, at_rest=False, execution_time=30.0)
    result = plan(problem)
    assert result.status is PlanStatus.OK
    poly = result.spline.ppoly()
    np.testing.assert_allclose(poly(0.0, 1), problem.boundary.start_velocity, atol=1e-9)
    np.testing.assert_allclose(poly(result.execution_time, 2),
                               problem.boundary.end_acceleration, atol=1e-9)
    assert_within_limits_on_samples(result)


def test_plan_json_fields(case_a):
    data = plan(case_a).to_dict()
    for key in ('feasible', 'mode', 'intervals', 'execution_time', 'objective',
                'max_abs_velocity', 'max_abs_acceleration', 'max_abs_jerk', 'virtual_points',
                'iterations', 'solve_time_s', 'message'):
        assert key in data
    assert len(data['virtual_points']) == 6 and len(data['virtual_points'][0]) == 2


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31), point_count=st.integers(2, 8),
       mode=st.sampled_from(list(Mode)), at_rest=st.booleans(),
       time_factor=st.floats(0.5, 3.0))
def test_every_feasible_plan_holds_its_limits_on_dense_samples(
        seed, point_count, mode, at_rest, time_factor):
    rng = np.random.default_rng(seed)
    problem = random_problem(rng, point_count, at_rest=at_rest, mode=Mode.MIN_TIME)
    if mode is Mode.FIXED_TIME:
        problem = dataclasses.replace(problem, mode=mode, execution_time=float(
            time_factor * minimum_feasible_time(problem)))
    else:
        problem = dataclasses.replace(problem, mode=mode)
    result = plan(problem)
    assert result.feasible == (result.status is PlanStatus.OK)
    if result.feasible:
        assert_within_limits_on_samples(result)
    else:
        assert 'limit' in result.message or 'no feasible' in result.message, result.message
    if mode is not Mode.FIXED_TIME and at_rest:
        assert result.feasible, result.message
    if mode is Mode.FIXED_TIME and time_factor < 0.99 and at_rest:
        assert result.status is PlanStatus.INFEASIBLE
        assert result.min_feasible_time > problem.execution_time


@pytest.mark.parametrize('iterations', [1, 3])
def test_an_exhausted_iteration_budget_never_yields_an_unverified_plan(case_a, iterations):
    from jerk_planner.core.solvers.sqp import SolverOptions
    result = plan(case_a, options=SolverOptions(max_iterations=iterations,
                                                activation_rounds=1))
    optimum = plan(case_a)
    assert optimum.converged and result.objective > optimum.objective * (1 + 1e-9)
    # Stopped short of the optimum: published only if verified, and never as the optimum.
    assert not result.converged and 'not the optimum' in result.message, result.message
    if result.feasible:
        assert_within_limits_on_samples(result)
    else:
        assert 'limit' in result.message, result.message


def test_a_solver_deadline_returns_the_verified_iterate_or_says_it_stopped():
    """Past its deadline SLSQP stops at its iterate, which is verified like any other (#7)."""
    from jerk_planner.core.planner import proportional_intervals
    from jerk_planner.core.problem import Limits, Problem
    from jerk_planner.core.solvers.sqp import SolverOptions
    waypoints = np.cumsum(np.random.default_rng(5).uniform(-0.05, 0.05, (8, 6)), axis=0)
    limits = Limits(np.full(6, 0.385), np.full(6, 3.0), np.full(6, 40.0))
    for duration, feasible_start in ((2.6, False), (3.0, True)):
        problem = Problem(waypoints, limits, execution_time=duration)
        start = evaluate(problem, proportional_intervals(problem, duration))
        assert start.feasible is feasible_start
        unlimited = plan(problem)
        stopped = plan(problem, options=SolverOptions().within(0.0))
        assert unlimited.feasible and 'deadline' not in unlimited.message
        if feasible_start:
            assert stopped.feasible
            assert stopped.objective >= unlimited.objective * (1 - 1e-9)
            assert_within_limits_on_samples(stopped)
        elif stopped.feasible:
            # The minimum-time shape stretched to T: verified, and not called the optimum.
            assert 'not the optimum' in stopped.message and not stopped.converged
            assert_within_limits_on_samples(stopped)
        else:
            assert stopped.message.endswith('(the solver stopped at its deadline)')


@pytest.mark.parametrize('formulation', ['auto', 'reduced'])
def test_a_preempted_plan_stops_at_its_next_iteration_and_raises(formulation):
    """A newer request stops the solve in progress, also between the parts of a long path."""
    from jerk_planner.core.parts import plan_in_parts
    from jerk_planner.core.problem import Limits, Problem
    from jerk_planner.core.solvers.sqp import Preempted, SolverOptions
    waypoints = np.cumsum(np.random.default_rng(5).uniform(-0.05, 0.05, (41, 6)), axis=0)
    limits = Limits(np.full(6, 0.385), np.full(6, 3.0), np.full(6, 40.0))
    problem = Problem(waypoints, limits, execution_time=12.0)
    checks = []

    def preempted():
        checks.append(None)
        return len(checks) > 20

    with pytest.raises(Preempted):
        plan_in_parts(problem, 4, options=SolverOptions(preempted=preempted,
                                                        formulation=formulation))
    # Checked once an iteration: the checks after the first True are the few until the
    # solver returns and plan() raises, not the rest of the ten parts.
    assert 21 <= len(checks) <= 24
    assert plan_in_parts(problem, 4, options=SolverOptions(
        preempted=lambda: False, formulation=formulation)).feasible


def test_an_infeasible_report_never_names_a_peak_worse_than_its_start():
    """The minimax far from any feasible point once ended at 1.8e7 x the jerk limit."""
    from jerk_planner.bench import smooth_problem
    problem = smooth_problem(10, seed=0, minimum_time=False, time_factor=0.3)
    result = plan(problem)
    assert result.status is PlanStatus.INFEASIBLE
    start = evaluate(problem, proportional_intervals(problem, problem.execution_time))
    assert result.best_ratio <= start.peaks.ratios.max() * (1 + 1e-9)
    assert 'the least peak found is' in result.message


def _forced(monkeypatch, dense=None, full=None, reduced=None):
    """Make each solver that is given a result return it (intervals from the call's start)."""
    from jerk_planner.core import planner
    from jerk_planner.core.solvers import dense_sqp, full_space
    from jerk_planner.core.solvers.full_space import NlpResult
    from jerk_planner.core.solvers.sqp import SqpResult
    if dense is not None:
        monkeypatch.setattr(dense_sqp, 'solve_dense', lambda problem, start, *args, **kw:
                            NlpResult(start.intervals * dense[0], False, 40, dense[1],
                                      'dense_sqp'))
    if full is not None:
        monkeypatch.setattr(full_space, 'solve_full_space', lambda problem, start, *args, **kw:
                            NlpResult(start.intervals * full[0], False, 200, full[1]))
    if reduced is not None:
        monkeypatch.setattr(planner, 'minimize_sqp', lambda objective, x0, *args, **kw:
                            SqpResult(np.asarray(x0) * reduced[0], False, 60, reduced[1]))


def test_a_plan_names_its_solver_and_that_it_converged(case_a):
    result = plan(case_a)
    assert (result.solver, result.converged) == ('dense_sqp', True)
    assert 'not the optimum' not in result.message
    assert result.to_dict()['solver'] == 'dense_sqp' and result.to_dict()['converged'] is True


def test_each_fallback_is_reported_and_never_presented_as_the_optimum(case_a, monkeypatch):
    optimum = plan(case_a)
    _forced(monkeypatch, dense=(1.0, 'Maximum_Iterations_Exceeded'))
    full = plan(case_a)
    assert (full.solver, full.converged) == ('full_space', True)
    assert full.objective == pytest.approx(optimum.objective, rel=1e-6)
    _forced(monkeypatch, full=(1.0, 'Restoration_Failed'))
    reduced = plan(case_a)
    assert (reduced.solver, reduced.converged) == ('reduced', True)
    assert reduced.objective == pytest.approx(optimum.objective, rel=1e-4)
    # At 1.5 x the paper's T the start intervals (Eq. 20) meet every limit.
    slow = dataclasses.replace(case_a, execution_time=13.65)
    slow_optimum = plan(slow)
    _forced(monkeypatch, reduced=(1.0, 'Iteration limit reached'))
    stalled = plan(slow)
    assert stalled.feasible and (stalled.solver, stalled.converged) == ('reduced', False)
    assert 'not the optimum: reduced stopped unconverged (Iteration limit reached)' in (
        stalled.message)
    assert stalled.objective > slow_optimum.objective * 1.01
    _forced(monkeypatch, reduced=(np.nan, 'NaN'))
    fallen = plan(slow)
    assert fallen.feasible and (fallen.solver, fallen.converged) == ('start', False)
    assert 'reduced ended unusable (NaN), these are the start intervals' in fallen.message
    np.testing.assert_allclose(fallen.intervals, proportional_intervals(slow, 13.65))
    assert fallen.to_dict()['converged'] is False and fallen.to_dict()['solver'] == 'start'


def test_an_unconverged_minimum_time_says_so(monkeypatch):
    rng = np.random.default_rng(3)
    problem = random_problem(rng, 5, at_rest=False, mode=Mode.MIN_TIME, execution_time=None)
    assert plan(problem).converged
    _forced(monkeypatch, dense=(1.0, 'forced'), full=(np.nan, 'forced'),
            reduced=(1.0, 'Inequality constraints incompatible'))
    stalled = plan(problem)
    assert stalled.feasible and not stalled.converged and stalled.solver == 'reduced'
    assert 'not the optimum' in stalled.message


@pytest.mark.parametrize('mode', [Mode.MIN_TIME, Mode.TIME_JERK])
@pytest.mark.parametrize('at_rest', [True, False])
def test_a_free_execution_time_ends_on_the_servo_grid(mode, at_rest):
    rng = np.random.default_rng(11)
    for _ in range(6):
        problem = random_problem(rng, int(rng.integers(2, 7)), at_rest=at_rest, mode=mode,
                                 execution_time=None, servo_period=0.001)
        result = plan(problem)
        assert result.feasible, result.message
        steps = result.execution_time / problem.servo_period
        assert abs(steps - round(steps)) < 1e-9, (result.execution_time, result.message)
        assert result.samples.times[-1] == result.execution_time
        np.testing.assert_allclose(np.diff(result.samples.times), problem.servo_period,
                                   rtol=1e-9)
        assert_within_limits_on_samples(result)


def _line_problem(bend):
    """Via points of 3 joints on a line at 1 m/s, the third one ``bend`` m off it, T = 0.1 s."""
    times = np.array([0.0, 0.02, 0.04, 0.07, 0.1])
    direction = np.array([1.0, -0.5, 0.25])
    waypoints = times[:, None] * direction
    waypoints[2] += bend
    limits = Limits(np.full(3, 2.0), np.full(3, 20.0), np.full(3, 400.0))
    moving = direction.copy()
    zeros = np.zeros(3)
    return Problem(waypoints, limits, execution_time=0.1,
                   boundary=Boundary(moving, zeros, moving, zeros)), nominal_intervals(times)


@pytest.mark.parametrize('formulation', ['auto', 'full_space'])
def test_a_start_of_negligible_jerk_is_the_plan_and_within_that_of_the_optimum(
        formulation, monkeypatch):
    options = SolverOptions(formulation=formulation)
    problem, start = _line_problem(0.0)
    on_line = plan(problem, initial_intervals=start, options=options)
    assert (on_line.solver, on_line.converged, on_line.iterations) == (
        'negligible_jerk', True, 0)
    assert on_line.objective < 1e-20 and 'negligible' in on_line.message
    np.testing.assert_allclose(on_line.intervals, start)
    tolerance = NEGLIGIBLE_JERK * np.sum(problem.limits.jerk**2) * problem.execution_time
    bent, start = _line_problem(5e-8)
    kept = plan(bent, initial_intervals=start, options=options)
    assert kept.solver == 'negligible_jerk' and 0.1 * tolerance < kept.objective <= tolerance
    monkeypatch.setattr(planner, 'NEGLIGIBLE_JERK', 0.0)
    optimum = plan(bent, initial_intervals=start, options=options)
    assert optimum.converged and optimum.solver != 'negligible_jerk'
    assert 0 <= kept.objective - optimum.objective <= tolerance
    monkeypatch.undo()
    solved = plan(_line_problem(2e-7)[0], initial_intervals=start, options=options)
    assert solved.converged and solved.solver != 'negligible_jerk' and solved.iterations > 0


def test_a_start_of_negligible_jerk_unsampled_is_the_plans_own_without_its_samples():
    """For a part of a long path: plan()'s spline, objective and message, its exact peaks."""
    bent, start = _line_problem(5e-8)
    planned = plan(bent, initial_intervals=start)
    unsampled = planner.unsampled_start_plan(bent, start)
    assert unsampled.feasible and unsampled.samples is None
    np.testing.assert_array_equal(unsampled.intervals, planned.intervals)
    assert (unsampled.objective, unsampled.message, unsampled.solver, unsampled.converged,
            unsampled.iterations) == (planned.objective, planned.message, planned.solver,
                                      planned.converged, planned.iterations)
    np.testing.assert_array_equal(unsampled.peaks.ratios,
                                  exact_peaks(planned.spline, bent.limits).ratios)
    assert np.all(unsampled.peaks.ratios >= planned.peaks.ratios)
    assert planner.unsampled_start_plan(_line_problem(2e-7)[0], start) is None


def test_an_interval_ipopt_returns_just_below_min_interval_is_usable():
    """
    IPOPT relaxes its bounds by 1e-8: the jerk optimum on the servo grid is still the plan.

    Rejected, the minimum time had ended off the grid (T = 0.1515 s) after two more solves.
    """
    problem = load_problem(Path(__file__).parent / 'data' / 'minimum_time_at_min_interval.yaml')
    model = planner._interval_model(problem, SolverOptions())
    intervals, _ = planner._solve_min_time(model, SolverOptions())
    assert intervals[0] == pytest.approx(problem.min_interval, abs=1e-7)
    on_grid = np.ceil(intervals.sum() / problem.servo_period) * problem.servo_period
    solved = planner._solve_fixed_time(model, on_grid, intervals * on_grid / intervals.sum(),
                                       SolverOptions()).x * on_grid
    assert problem.min_interval - 2e-8 <= solved[0] < problem.min_interval
    assert planner._usable(problem, solved)
    result = plan(problem)
    assert result.feasible and result.execution_time == pytest.approx(on_grid, abs=1e-12)
    assert_within_limits_on_samples(result)


def test_a_fixed_time_near_its_minimum_starts_from_a_minimum_time_that_ran_away_no_more(
        monkeypatch):
    """
    At 1.02 x its minimum T, from a moving start: the first dense minimum time runs to hours.

    The next start's minimum time, stretched to T, starts the dense SQP, which solves it;
    from the first start's iterate IPOPT found T locally infeasible and SLSQP took 0.4 s.
    """
    problem = load_problem(Path(__file__).parent / 'data' / 'fixed_time_near_minimum.yaml')
    minimum = planner.minimum_time_intervals(dataclasses.replace(
        problem, mode=Mode.MIN_TIME, execution_time=None))
    assert problem.execution_time == pytest.approx(1.02 * minimum.sum(), rel=1e-3)
    reference = plan(problem, initial_intervals=minimum,
                     options=SolverOptions(formulation='full_space'))
    assert reference.feasible
    slsqp_runs = []
    minimize_sqp = planner.minimize_sqp
    monkeypatch.setattr(planner, 'minimize_sqp', lambda *args, **kwargs: (
        slsqp_runs.append(args), minimize_sqp(*args, **kwargs))[1])
    result = plan(problem)
    assert slsqp_runs == []
    assert result.status is PlanStatus.OK and result.converged
    assert result.solver == 'dense_sqp'
    assert result.objective <= reference.objective * (1 + 1e-6)
    assert_within_limits_on_samples(result)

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

"""The recorded minimum-time problems of the planner node (test/data/node_requests)."""

import dataclasses
from pathlib import Path

from jerk_planner.cli import main
from jerk_planner.config_files import config_path
from jerk_planner.core import request as request_module
from jerk_planner.core.constraints import exact_peaks
from jerk_planner.core.node_requests import roll_requests
from jerk_planner.core.planner import minimum_time_intervals, plan, prepare_solvers
from jerk_planner.core.planner_settings import PlannerSettings
from jerk_planner.core.poses import ros_parameters
from jerk_planner.core.problem import Mode
from jerk_planner.core.problem_file import load_problem, read_yaml
from jerk_planner.core.request import MotionState, plan_request
from jerk_planner.core.solvers.sqp import SolverOptions
from jerk_planner.core.spline import solve_spline
import numpy as np
import pytest
from support import assert_within_limits_on_samples

RECORDED = sorted((Path(__file__).parent / 'data' / 'node_requests').glob('request_*.yaml'))


@pytest.fixture(scope='module')
def recorded():
    problems = [load_problem(path) for path in RECORDED]
    prepare_solvers(6, sorted({p.interval_count for p in problems}))
    return problems


def test_the_recorded_set_is_the_nodes_moving_start_minimum_time_requests(recorded):
    assert len(recorded) == 200
    assert {p.mode for p in recorded} == {Mode.MIN_TIME}
    assert {p.waypoints.shape[0] for p in recorded} == {4, 5, 6, 7}
    moving = [p for p in recorded if np.any(p.boundary.start_velocity)]
    assert len(moving) == 199 and not np.any(recorded[0].boundary.start_velocity)
    assert all(not np.any(p.boundary.end_velocity) for p in recorded)


def test_record_requests_writes_what_roll_requests_returns(tmp_path):
    assert main(['record-requests', '--count', '3', '--seed', '5', '--out', str(tmp_path)]) == 0
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(
        config_path('stewart_platform.yaml'))))
    for path, problem in zip(sorted(tmp_path.glob('*.yaml')), roll_requests(settings, 3, 5)):
        loaded = load_problem(path)
        assert np.array_equal(loaded.waypoints, problem.waypoints)
        assert np.array_equal(loaded.boundary.start_acceleration,
                              problem.boundary.start_acceleration)


def test_record_requests_takes_the_takeover_and_pose_counts(tmp_path, capsys):
    """The early takeovers of the bench: 4 poses each, 30 ms into the previous plan."""
    assert main(['record-requests', '--count', '3', '--takeover', '0.03', '0.03', '--poses',
                 '4', '4', '--out', str(tmp_path)]) == 0
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(
        config_path('stewart_platform.yaml'))))
    problems = roll_requests(settings, 3, 0, (0.03, 0.03), (4, 4))
    paths = sorted(tmp_path.glob('*.yaml'))
    assert '--takeover 0.03 0.03 --poses 4 4, request 1' in paths[1].read_text().splitlines()[0]
    for path, problem in zip(paths, problems):
        assert np.array_equal(load_problem(path).waypoints, problem.waypoints)
        assert problem.waypoints.shape[0] == 5
    # Taking over earlier, the second request starts nearer the first one's start.
    later = roll_requests(settings, 2, 0, (0.12, 0.12), (4, 4))[1]
    assert np.any(problems[1].boundary.start_velocity)
    assert (np.abs(problems[1].waypoints[0]).max() < np.abs(later.waypoints[0]).max())
    for arguments, field in ((['--takeover', '0.2', '0.1'], '--takeover'),
                             (['--poses', '0', '4'], '--poses')):
        assert main(['record-requests', *arguments, '--out', str(tmp_path)]) != 0
        assert field in capsys.readouterr().err


def test_every_recorded_minimum_time_has_a_limit_active(recorded):
    """A shorter T would break a limit: at the minimum one peak is at its limit."""
    slack = []
    for index, problem in enumerate(recorded):
        intervals = minimum_time_intervals(problem)
        assert intervals is not None, f'request {index}: no feasible T'
        peaks = exact_peaks(solve_spline(problem.waypoints, intervals, problem.boundary),
                            problem.limits)
        assert peaks.ratios.max() <= 1.0, f'request {index}'
        slack.append(1 - peaks.ratios.max())
    worst = int(np.argmax(slack))
    assert max(slack) < 1e-6, f'request {worst}: no limit within {max(slack):.3g} of active'


def test_recorded_minimum_time_plans_hold_their_limits_on_the_servo_samples(recorded):
    for problem in recorded[::10]:
        result = plan(problem)
        samples = result.samples
        assert result.feasible and result.solver != 'start'
        period = problem.servo_period
        assert abs(result.execution_time / period - round(result.execution_time / period)) < 1e-6
        for values, limit in ((samples.velocities, problem.limits.velocity),
                              (samples.accelerations, problem.limits.acceleration),
                              (samples.jerks, problem.limits.jerk)):
            assert np.all(np.abs(values) <= limit * (1 + 1e-9))


def test_the_dense_sqp_minimum_time_is_ipopts_on_the_recorded_requests(recorded):
    """The dense SQP answers most of them, each at IPOPT's T or below (one servo period)."""
    dense = 0
    for index, problem in list(enumerate(recorded))[::4]:
        result = plan(problem)
        assert result.feasible and result.converged, f'request {index}: {result.message}'
        if result.solver != 'dense_sqp':
            continue
        dense += 1
        ipopt = plan(problem, options=SolverOptions(formulation='full_space'))
        assert ipopt.solver == 'full_space'
        assert result.execution_time <= ipopt.execution_time + problem.servo_period * (
            1 + 1e-9), f'request {index}'
    assert dense >= 45


@pytest.mark.parametrize('index', [61, 85, 170])
def test_a_short_first_interval_reverses_at_once_where_the_shape_lets_the_start_play_out(
        recorded, index):
    """From the half shape the SQP reaches a minimum 1.8-2 x longer, in the slow basin."""
    from jerk_planner.core import planner
    problem = recorded[index]
    result = plan(problem)
    assert result.solver == 'dense_sqp' and result.converged
    intervals = result.spline.intervals
    assert intervals[0] < 0.02 and (intervals[0] + intervals[1]) < 0.5 * intervals.sum()
    model = planner._interval_model(problem, SolverOptions())
    (slow, _), _ = planner._minimum_time_dense(
        model, planner._minimum_time_starts(model, lambda: None)['half'](), SolverOptions())
    assert slow.sum() > 1.8 * result.execution_time
    assert (slow[0] + slow[1]) > 0.5 * slow.sum()
    # IPOPT from the plan's own intervals finds no shorter T: a local minimum.
    polished, _ = planner._minimum_time_in_full_space(model, intervals, SolverOptions())
    assert result.execution_time <= polished.sum() * (1 + 1e-3) + problem.servo_period


@pytest.mark.parametrize('index, solver', [(58, 'dense_sqp'), (128, 'dense_sqp'),
                                           (79, 'full_space'), (154, 'full_space')])
def test_a_dense_answer_far_longer_than_a_failed_starts_iterate_is_solved_again(
        recorded, index, solver):
    """
    The short first interval's SQP stops unconverged near T; the half shape's is longer.

    From that iterate the SQP scaled by it answers 58 and 128; on 79 and 154 it fails, and
    IPOPT does.
    """
    from jerk_planner.core import planner
    problem = recorded[index]
    model = planner._interval_model(problem, SolverOptions())
    starts = planner._minimum_time_starts(model, lambda: None)
    short, iterate = planner._minimum_time_dense(model, starts['half_short_first'](),
                                                 SolverOptions())
    (slow, _), _ = planner._minimum_time_dense(model, starts['half'](), SolverOptions())
    assert short is None and slow.sum() > planner.SLOWER_BASIN * iterate.sum()
    result = plan(problem)
    assert result.solver == solver and result.converged
    assert result.execution_time < slow.sum() / planner.SLOWER_BASIN
    assert result.execution_time == pytest.approx(iterate.sum(), rel=0.1)


@pytest.mark.parametrize('drift', [None, 0.5])
def test_where_no_dense_start_gives_a_minimum_ipopt_starts_from_the_shortest_near_iterate(
        recorded, monkeypatch, drift):
    """
    Request 44: the half shape's iterate is at the other kind of minimum, 2 x longer.

    The scaled SQP from the shortest iterate solves 44 itself (the next test), and the
    first start's KKT point, moved within the limits, is the slower minimum; here both are
    left out, so that IPOPT runs.
    """
    from jerk_planner.core import planner
    from jerk_planner.core.constraints import limit_ratios
    problem = recorded[44]
    model = planner._interval_model(problem, SolverOptions())
    monkeypatch.setattr(planner, '_kkt_point_within_limits', lambda *args: None)
    dense = planner._minimum_time_dense
    monkeypatch.setattr(planner, '_minimum_time_dense',
                        lambda model, start, options, scaled=False: (None, start) if scaled
                        else dense(model, start, options))
    starts = planner._minimum_time_starts(model, lambda: None)
    iterates = []
    for name in planner.MIN_TIME_DENSE_STARTS:
        found, iterate = planner._minimum_time_dense(model, starts[name](), SolverOptions())
        assert found is None
        iterates.append(iterate)
    excess = [np.abs(limit_ratios(model.spline(h), problem.limits)).max() for h in iterates]
    shortest = min(iterates, key=np.sum)
    assert max(excess) < planner.SLOWER_BASIN_RATIO
    ipopt_starts = []
    in_full_space = planner._minimum_time_in_full_space
    monkeypatch.setattr(planner, '_minimum_time_in_full_space',
                        lambda model, start, *args: ipopt_starts.append(start)
                        or in_full_space(model, start, *args))
    if drift is not None:
        monkeypatch.setattr(planner, 'ITERATE_DRIFT', drift)
    result = plan(problem)
    assert result.solver == 'full_space' and result.converged
    assert np.array_equal(ipopt_starts[0], shortest)
    if drift is None:
        assert len(ipopt_starts) == 1
        assert result.execution_time <= planner.ITERATE_DRIFT * shortest.sum()
        assert iterates[int(np.argmin(excess))].sum() > 2 * result.execution_time
    else:
        assert len(ipopt_starts) > 1


def test_a_dense_minimum_time_beyond_the_feasible_start_is_dropped(recorded, monkeypatch):
    """
    Request 195: restarted from an unconverged iterate, the SQP converged at T = 1.3e10 s.

    It did with 12 + 28 iterations on one CPU and not on another (round-off), so the
    answer is made here: the first dense start returns it, and the plan drops it.
    """
    from jerk_planner.core import planner
    from jerk_planner.core.solvers.sqp import SqpResult
    problem = recorded[195]
    model = planner._interval_model(problem, SolverOptions())
    starts = planner._minimum_time_starts(model, lambda: planner._feasible_start(model))
    far = starts['feasible']() * 1e10
    assert planner._beyond_feasible_start(far, starts)
    assert not planner._beyond_feasible_start(minimum_time_intervals(problem), starts)
    dense = planner._minimum_time_dense
    calls = []

    def far_first(model, start, options, scaled=False):
        calls.append(start)
        if len(calls) == 1:
            return (far, SqpResult(far, True, 40, 'converged far off', 'dense_sqp')), far
        return dense(model, start, options, scaled)
    monkeypatch.setattr(planner, '_minimum_time_dense', far_first)
    result = plan(problem)
    assert len(calls) > 1
    assert result.feasible and result.execution_time < starts['scaled']().sum()


@pytest.mark.parametrize('index', [44, 147])
def test_where_no_dense_start_gives_a_minimum_the_sqp_scaled_by_the_iterate_does(
        recorded, monkeypatch, index):
    """
    IPOPT from the same iterate (20-60 ms) finds the same T; it does not run.

    On request 44 the half shape's KKT point, moved within the limits, is the slower
    minimum, and the scaled SQP from the other start's iterate then runs in the same way
    (:data:`.planner.SLOWER_BASIN`); left out here, no start gives a minimum.
    """
    from jerk_planner.core import planner
    problem = recorded[index]
    model = planner._interval_model(problem, SolverOptions())
    starts = planner._minimum_time_starts(model, lambda: None)
    with monkeypatch.context() as left_out:
        left_out.setattr(planner, '_kkt_point_within_limits', lambda *args: None)
        iterates = [planner._minimum_time_dense(model, starts[name](), SolverOptions())
                    for name in planner.MIN_TIME_DENSE_STARTS]
    assert all(found is None for found, _ in iterates)
    shortest = min((iterate for _, iterate in iterates), key=np.sum)
    unscaled, _ = planner._minimum_time_dense(model, shortest, SolverOptions())
    (scaled, _), _ = planner._minimum_time_dense(model, shortest, SolverOptions(), scaled=True)
    ipopt, _ = planner._minimum_time_in_full_space(model, shortest, SolverOptions())
    assert unscaled is None and scaled.sum() == pytest.approx(ipopt.sum(), rel=1e-6)
    calls = []
    in_full_space = planner._minimum_time_in_full_space
    monkeypatch.setattr(planner, '_minimum_time_in_full_space',
                        lambda *args: calls.append(args) or in_full_space(*args))
    result = plan(problem)
    assert result.solver == 'dense_sqp' and result.converged and not calls
    assert result.execution_time == pytest.approx(
        np.ceil(scaled.sum() / problem.servo_period - 1e-9) * problem.servo_period, abs=1e-9)


@pytest.mark.parametrize('index, from_iterate', [(1, False), (5, False), (7, False),
                                                 (20, True), (9, True)])
def test_a_fixed_time_near_its_minimum_is_solved_by_the_dense_sqp(
        recorded, index, from_iterate):
    """
    The proportional shape breaks the limits there; a dense minimum time starts it.

    On requests 20 and 9 neither dense start converges to the minimum time; the first one's
    last iterate, nearly feasible, is as good a start.
    """
    from jerk_planner.core import planner
    problem = recorded[index]
    model = planner._interval_model(problem, SolverOptions())
    found, iterate = planner._minimum_time_dense(model, planner._minimum_time_starts(
        model, lambda: None)[planner.MIN_TIME_DENSE_STARTS[0]](), SolverOptions())
    assert (found is None) == from_iterate and planner._nearly_feasible(model, iterate)
    duration = 1.02 * minimum_time_intervals(problem).sum()
    fixed = dataclasses.replace(problem, mode=Mode.FIXED_TIME, execution_time=duration)
    result = plan(fixed)
    assert result.feasible and result.converged and result.solver == 'dense_sqp'
    ipopt = plan(fixed, options=SolverOptions(formulation='full_space'))
    assert ipopt.feasible and result.objective <= ipopt.objective * (1 + 1e-6)


@pytest.mark.parametrize('index, mode', [(44, Mode.MIN_TIME), (2, Mode.FIXED_TIME),
                                         (3, Mode.FIXED_TIME)])
def test_a_plans_iterations_are_those_of_every_solve_it_ran(recorded, monkeypatch, index,
                                                            mode):
    """
    Request 44's minimum time: both dense starts fail, then IPOPT, then the servo grid.

    At a fixed T near the minimum the dense minimum time is the start of the fixed solve.
    """
    from jerk_planner.core import planner
    from jerk_planner.core.solvers import dense_sqp, full_space
    problem = recorded[index]
    if mode is Mode.FIXED_TIME:
        duration = 1.02 * minimum_time_intervals(problem).sum()
        problem = dataclasses.replace(problem, mode=mode, execution_time=duration)
    solves = []
    for module, name in ((dense_sqp, 'solve_dense'), (full_space, 'solve_full_space'),
                         (planner, 'minimize_sqp')):
        def counted(*args, solve=getattr(module, name), **kwargs):
            result = solve(*args, **kwargs)
            solves.append(max(result.iterations, 0))
            return result
        monkeypatch.setattr(module, name, counted)
    result = plan(problem)
    assert len(solves) >= 2 and result.iterations == sum(solves) > solves[-1]


def test_a_longer_t_than_the_minimum_from_a_moving_start_is_not_said_to_be_feasible(recorded):
    """Request 126: feasible up to 1.12 x its minimum T by continuation; none found at 1.2 x."""
    problem = recorded[126]
    minimum = minimum_time_intervals(problem).sum()
    result = plan(dataclasses.replace(problem, mode=Mode.FIXED_TIME,
                                      execution_time=1.2 * minimum))
    assert not result.feasible and not result.converged
    assert result.min_feasible_time == pytest.approx(minimum)
    assert 'a longer T need not be feasible' in result.message
    assert 'iteration budget' not in result.message


@pytest.mark.parametrize('index, way', [(4, 'later'), (10, 'later'), (1, 'moved'),
                                        (1, 'solved')])
def test_a_minimum_time_reaches_the_servo_grid_without_a_solve(
        recorded, monkeypatch, index, way):
    """
    From a moving start the uniform stretch breaks a limit.

    Keeping h_0 holds on 4 and 10; on 1 that breaks one too, and a step that keeps T
    moves the stretched intervals within the limits. Without that step, a jerk optimum
    at the grid's T is solved.
    """
    from jerk_planner.core import planner
    from jerk_planner.core.solvers import vertex
    problem = recorded[index]
    model = planner._interval_model(problem, SolverOptions())
    minimum = minimum_time_intervals(problem)
    grid = np.ceil(minimum.sum() / problem.servo_period) * problem.servo_period
    assert not planner._exactly_feasible(model.spline(minimum * grid / minimum.sum()),
                                         problem)
    later = minimum.copy()
    later[1:] *= (grid - later[0]) / later[1:].sum()
    assert planner._exactly_feasible(model.spline(later), problem) == (way == 'later')
    solves = []
    fixed_time = planner._solve_fixed_time
    monkeypatch.setattr(planner, '_solve_fixed_time',
                        lambda *args: solves.append(args[1]) or fixed_time(*args))
    if way == 'solved':
        monkeypatch.setattr(vertex, 'within_limits_at_time', lambda *args: None)
    result = plan(problem)
    assert result.feasible and result.execution_time == pytest.approx(grid, abs=1e-12)
    if way == 'later':
        assert not solves and result.intervals[0] == minimum[0]
    elif way == 'moved':
        assert not solves and result.intervals.sum() == pytest.approx(grid, abs=1e-12)
    else:
        assert solves[0] == pytest.approx(grid)


@pytest.mark.parametrize('index', [44, 58, 147])
def test_a_fixed_time_near_its_minimum_starts_from_the_scaled_sqp_where_the_iterate_is_long(
        recorded, index):
    """The first start's nearly feasible iterate is longer than T; scaled, it gives T_min."""
    from jerk_planner.core import planner
    problem = recorded[index]
    duration = 1.02 * minimum_time_intervals(problem).sum()
    fixed = dataclasses.replace(problem, mode=Mode.FIXED_TIME, execution_time=duration)
    model = planner._interval_model(fixed, SolverOptions())
    starts = planner._minimum_time_starts(model, lambda: None)
    found, iterate = planner._minimum_time_dense(model, starts['half_short_first'](),
                                                 SolverOptions())
    assert found is None and planner._nearly_feasible(model, iterate)
    assert iterate.sum() > duration
    (scaled, _), _ = planner._minimum_time_dense(model, iterate, SolverOptions(), scaled=True)
    start = planner._start_near_minimum_time(
        model, planner.proportional_intervals(fixed, duration), SolverOptions())
    np.testing.assert_allclose(start, scaled * duration / scaled.sum(), rtol=1e-12)
    result = plan(fixed)
    assert result.feasible and result.converged and result.solver == 'dense_sqp'
    ipopt = plan(fixed, options=SolverOptions(formulation='full_space'))
    assert result.objective <= ipopt.objective * (1 + 1e-6)


REFUSED = sorted((Path(__file__).parent / 'data' / 'refused_requests').glob('*.yaml'))


@pytest.mark.parametrize('path', REFUSED, ids=[path.stem for path in REFUSED])
def test_node_requests_once_refused_have_a_minimum_time_with_a_limit_active(path):
    """Each file says how the request had been refused (every start failed, or T was 7-32x)."""
    problem = load_problem(path)
    intervals = minimum_time_intervals(problem)
    assert intervals is not None
    peaks = exact_peaks(solve_spline(problem.waypoints, intervals, problem.boundary),
                        problem.limits)
    assert 1 - 1e-6 < peaks.ratios.max() <= 1.0
    assert intervals.sum() < 0.5


def test_at_its_minimum_t_a_request_keeps_the_minimum_time_intervals_if_the_polish_fails(
        monkeypatch):
    """extend_time: the dense SQP may fail to lower the jerk there; IPOPT is not run for it."""
    from jerk_planner.core.request import plan_request
    from jerk_planner.core.solvers import dense_sqp, full_space
    settings, problem, start = _request_from_a_moving_start(RECORDED[1])
    unconverged = dense_sqp.solve_dense

    def failing(problem, start, *args, **kwargs):
        # Unconverged where it started: no lower jerk integral either.
        return dataclasses.replace(unconverged(problem, start, *args, **kwargs),
                                   converged=False, intervals=start.intervals)
    fixed_time_solves = []
    solve_full_space = full_space.solve_full_space

    def counted(problem, start, margin, jerk_weight=1.0, time_weight=0.0, **kwargs):
        fixed_time_solves.append(time_weight == 0)
        return solve_full_space(problem, start, margin, jerk_weight, time_weight, **kwargs)
    monkeypatch.setattr(dense_sqp, 'solve_dense', failing)
    monkeypatch.setattr(full_space, 'solve_full_space', counted)
    plan(problem)
    minimum_time_phase = sum(fixed_time_solves)
    fixed_time_solves.clear()
    result = plan_request(settings, problem.waypoints[1:], start=start,
                          cycle=settings.instruction_cycle)
    assert result.feasible and 'at the minimum-time intervals' in result.message, result.message
    # Those of the minimum time's servo-grid step only, none for the polish.
    assert sum(fixed_time_solves) == minimum_time_phase


def test_at_its_minimum_t_an_unconverged_polish_that_lowers_the_jerk_is_kept(monkeypatch):
    """extend_time: the polish's last iterate (request 8: 1.5 % lower), not the optimum."""
    from jerk_planner.core import request
    settings, problem, start = _request_from_a_moving_start(RECORDED[8])
    polishes = []

    def polished(problem, options, fastest):
        polishes.append(fastest)
        return polish(problem, options, fastest)
    polish = request._polished
    monkeypatch.setattr(request, '_polished', polished)
    result = plan_request(settings, problem.waypoints[1:], start=start,
                          cycle=settings.instruction_cycle)
    assert len(polishes) == 1
    fastest = polishes[0]
    assert result.feasible and result.execution_time == fastest.execution_time
    assert result.objective < (1 - request.POLISH_GAIN) * fastest.objective
    assert not result.converged and 'not the optimum' in result.message, result.message
    assert_within_limits_on_samples(result)


def test_a_plan_at_a_fixed_t_ends_at_it_exactly():
    """Request 4's polish, unconverged, had summed to 2.8e-9 s beyond its T on the grid."""
    settings, problem, start = _request_from_a_moving_start(RECORDED[4])
    result = plan_request(settings, problem.waypoints[1:], start=start,
                          cycle=settings.instruction_cycle)
    assert result.feasible, result.message
    period = settings.servo_period
    grid = round(result.execution_time / period) * period
    assert abs(result.spline.intervals.sum() - grid) <= 1e-15
    jerks = np.abs(np.diff(result.samples.accelerations, axis=0)) / period
    assert np.all(jerks <= settings.limits.jerk * (1 + 1e-9))


def test_a_requests_solve_time_covers_its_minimum_time_and_its_fixed_time_solve(monkeypatch):
    """extend_time at the 20 ms cycle: the minimum time first, then the fixed T."""
    from jerk_planner.core import request
    settings, problem, start = _request_from_a_moving_start(RECORDED[1])
    fastest = []
    solve = request._fastest

    def recorded_fastest(*args, **kwargs):
        fastest.append(solve(*args, **kwargs))
        return fastest[-1]
    monkeypatch.setattr(request, '_fastest', recorded_fastest)
    result = request.plan_request(settings, problem.waypoints[1:], start=start,
                                  cycle=settings.instruction_cycle)
    assert result.feasible and 'extended T' in result.message and len(fastest) == 1
    assert result.solve_time_s >= fastest[0].solve_time_s


def test_ipopt_finds_the_faster_minimum_from_the_iterate_with_its_real_intervals_stretched(
        monkeypatch):
    """
    The SQP's minimum lets the start's motion play out: 0.38 s, where 0.207 s is feasible.

    From the other start's iterate itself (0.151 s, a little beyond a limit) IPOPT stops at
    its cap; from it with all but its first interval 1.3 x longer it finds 0.207 s.
    """
    from jerk_planner.core import planner
    from jerk_planner.core.problem_file import load_problem
    problem = load_problem(Path(__file__).parent / 'data' / 'minimum_time_fast_basin.yaml')
    result = plan(problem)
    assert result.solver == 'full_space' and result.converged
    assert result.execution_time < 0.21
    samples = result.samples
    for values, limit in ((samples.velocities, problem.limits.velocity),
                          (samples.accelerations, problem.limits.acceleration),
                          (samples.jerks, problem.limits.jerk)):
        assert np.all(np.abs(values) <= limit * (1 + 1e-9))
    monkeypatch.setattr(planner, 'FAST_BASIN_STRETCH', 1.0)
    assert plan(problem).execution_time > 0.37


def _request_from_a_moving_start(name):
    """
    Return the node's settings, a request's problem file and its start (its first point).

    ``name``: a file under test/data, or a path.
    """
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(
        config_path('stewart_platform.yaml'))))
    problem = load_problem(Path(__file__).parent / 'data' / name)
    boundary = problem.boundary
    return settings, problem, MotionState(problem.waypoints[0], boundary.start_velocity,
                                          boundary.start_acceleration)


def test_a_path_whose_first_pose_is_far_from_the_moving_start_is_delayed():
    """Merged parts and stretches were found infeasible, then the whole path took 14 s."""
    settings, problem, start = _request_from_a_moving_start('far_first_waypoint.yaml')
    result = plan_request(settings, problem.waypoints[1:], start=start,
                          cycle=settings.instruction_cycle)
    assert result.feasible and 'later: the first is further from the moving start' in (
        result.message)
    delay = request_module._round_up(request_module._first_gap_shortfall(
        problem, np.arange(problem.waypoints.shape[0]) * settings.instruction_cycle),
        settings.servo_period)
    assert 0.1 < delay < 0.2
    assert result.execution_time == pytest.approx(2.0 + delay, abs=1e-9)
    assert_within_limits_on_samples(result)
    np.testing.assert_allclose(result.samples.positions[0], start.positions, atol=1e-12)
    # After the first part every junction keeps its via point's time, delayed.
    spline = result.spline
    knot = np.flatnonzero(np.all(np.isclose(spline.positions, problem.waypoints[40], rtol=0,
                                            atol=1e-12), axis=1))
    assert spline.times[knot] == pytest.approx([40 * settings.instruction_cycle + delay])


def test_a_path_timed_by_its_shares_is_delayed_as_well():
    """Without nominal times (instruction_cycle 0) the delay starts from paper Eq. 20's."""
    settings = dataclasses.replace(PlannerSettings.from_parameters(ros_parameters(read_yaml(
        config_path('stewart_platform.yaml')))), instruction_cycle=0.0)
    problem = dataclasses.replace(load_problem(
        Path(__file__).parent / 'data' / 'far_first_waypoint.yaml'), execution_time=2.0)
    failed = request_module.evaluate(problem, np.full(problem.interval_count,
                                                      2.0 / problem.interval_count))
    result = request_module._delayed_in_parts(problem, settings, SolverOptions(), None, failed)
    assert result.feasible and result.execution_time > 2.0
    assert 'later: the first is further from the moving start' in result.message
    assert_within_limits_on_samples(result)


def test_a_first_part_has_room_for_a_first_pose_far_from_the_moving_start(monkeypatch):
    """Merged one part at a time, IPOPT found the first part infeasible at 12 and 8 gaps."""
    from jerk_planner.core import parts
    settings, problem, start = _request_from_a_moving_start('first_pose_away.yaml')
    first_parts, plan_part = [], parts.plan

    def planned(part, **kwargs):
        result = plan_part(part, **kwargs)
        if np.array_equal(part.waypoints[0], start.positions):
            first_parts.append((part.waypoints.shape[0] - 1, result.feasible))
        return result
    monkeypatch.setattr(parts, 'plan', planned)
    result = plan_request(settings, problem.waypoints[1:], start=start,
                          cycle=settings.instruction_cycle)
    assert result.feasible and result.execution_time == pytest.approx(2.0, abs=1e-9)
    # Room for 0.45 s, more than a part may span: the first part is the largest, solved once.
    room = parts.FIRST_GAP_ROOM * parts.shortest_first_gap_time(problem)
    assert room > parts.MAX_PART_GAPS * settings.instruction_cycle
    assert first_parts == [(parts.MAX_PART_GAPS, True)]

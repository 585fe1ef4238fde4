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

"""The solver policy's table is what plans report (jerk_planner.core.solvers.policy)."""
from dataclasses import replace

from jerk_planner.core.parts import plan_in_parts
from jerk_planner.core.planner import plan
from jerk_planner.core.problem import Anchoring, Mode
from jerk_planner.core.solvers import dense_sqp, full_space
from jerk_planner.core.solvers.policy import for_parts, solvers
from jerk_planner.core.solvers.sqp import SolverOptions
import numpy as np
import pytest
from support import assert_within_limits_on_samples, smooth_problem

pytestmark = pytest.mark.skipif(not full_space.available(), reason='needs casadi')
SMALL = smooth_problem(dense_sqp.DENSE_MAX_INTERVALS - 1, 1.0)
LARGE = smooth_problem(dense_sqp.DENSE_MAX_INTERVALS, 1.0)


def test_the_table_by_problem_class():
    auto = SolverOptions()
    assert SMALL.interval_count == dense_sqp.DENSE_MAX_INTERVALS
    assert solvers(SMALL, auto) == ('dense_sqp', 'full_space', 'reduced')
    assert solvers(LARGE, auto) == ('full_space', 'reduced')
    assert solvers(SMALL, auto, 'min_time') == ('dense_sqp', 'full_space', 'reduced')
    assert solvers(SMALL, auto, 'time_jerk') == ('full_space', 'reduced')
    assert solvers(LARGE, SolverOptions(formulation='dense_sqp'))[0] == 'dense_sqp'
    assert solvers(SMALL, SolverOptions(formulation='full_space'))[0] == 'full_space'
    anchored = replace(SMALL, anchoring=Anchoring(
        np.linspace(0, SMALL.execution_time, SMALL.waypoints.shape[0]), tolerance=0.01))
    for problem, options in ((anchored, auto), (SMALL, SolverOptions(finite_differences=True)),
                             (SMALL, SolverOptions(formulation='reduced'))):
        assert solvers(problem, options) == ('reduced',)
    assert for_parts(auto).formulation == 'full_space'
    assert not for_parts(auto).diagnose_infeasible and not for_parts(auto).fall_back


@pytest.mark.parametrize('problem, options, expected', [
    (SMALL, SolverOptions(), 'dense_sqp'),
    (LARGE, SolverOptions(), 'full_space'),
    (replace(SMALL, mode=Mode.MIN_TIME, execution_time=None), SolverOptions(), 'dense_sqp'),
    (replace(LARGE, mode=Mode.MIN_TIME, execution_time=None), SolverOptions(), 'full_space'),
    (SMALL, SolverOptions(finite_differences=True), 'reduced'),
    (SMALL, SolverOptions(formulation='reduced'), 'reduced'),
])
def test_a_plan_names_the_first_solver_of_its_row(problem, options, expected):
    result = plan(problem, options=options)
    assert result.feasible and result.converged
    assert result.solver == expected


def test_parts_of_a_long_path_are_solved_in_full_space():
    problem = smooth_problem(13, 1.2)
    result = plan_in_parts(problem, 4)
    assert result.feasible and set(result.solver.split('+')) == {'full_space'}


def test_a_part_ipopt_finds_infeasible_is_not_checked_by_slsqp(monkeypatch):
    from jerk_planner.core import planner
    checks = []
    solve = planner._solve_jerk_at_time

    def counted(*args, **kwargs):
        checks.append(args)
        return solve(*args, **kwargs)

    monkeypatch.setattr(planner, '_solve_jerk_at_time', counted)
    too_short = smooth_problem(5, 0.5)
    part = plan(too_short, options=for_parts(SolverOptions()))
    assert not part.feasible and not checks
    whole = plan(too_short, options=SolverOptions(formulation='full_space',
                                                  diagnose_infeasible=False))
    assert not whole.feasible and checks


def test_a_part_ipopt_stops_at_its_cap_is_not_handed_to_slsqp(monkeypatch):
    """SLSQP after IPOPT's cap once took 1.0 s on a node request's first part; it merges."""
    from jerk_planner.core import planner
    checks = []
    solve = planner._solve_jerk_at_time
    monkeypatch.setattr(planner, '_solve_jerk_at_time',
                        lambda *args, **kwargs: checks.append(args) or solve(*args, **kwargs))
    problem = smooth_problem(5, 1.2)
    capped = replace(SolverOptions(), max_iterations=3)
    part = plan(problem, options=for_parts(capped))
    assert not part.converged and part.solver in ('full_space', 'start') and not checks
    whole = plan(problem, options=replace(capped, formulation='full_space'))
    assert checks and whole.solver == 'reduced'


def test_parts_between_smooth_via_points_start_at_their_nominal_times(monkeypatch):
    """A 100-pose roll at the 20 ms cycle: parts start at their optimum, to a negligible jerk."""
    from jerk_planner.config_files import config_path
    from jerk_planner.core import planner
    from jerk_planner.core.node_requests import roll_poses
    from jerk_planner.core.planner_settings import PlannerSettings
    from jerk_planner.core.poses import ros_parameters
    from jerk_planner.core.problem_file import read_yaml
    from jerk_planner.core.request import plan_request
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(
        config_path('stewart_platform.yaml'))))
    waypoints = roll_poses(settings.platform, 0.0, 2.0, 101)[1:]
    result = plan_request(settings, waypoints, cycle=settings.instruction_cycle)
    assert result.feasible and result.converged
    assert 'negligible_jerk' in result.solver.split('+'), result.solver
    tolerance = planner.NEGLIGIBLE_JERK * np.sum(settings.limits.jerk**2) * result.execution_time
    monkeypatch.setattr(planner, 'NEGLIGIBLE_JERK', 0.0)
    solved = plan_request(settings, waypoints, cycle=settings.instruction_cycle)
    assert 'negligible_jerk' not in solved.solver.split('+')
    assert abs(result.objective - solved.objective) <= tolerance


def _moving_start_parts_request(monkeypatch, fail_points=None):
    """
    100 poses reversing a roll 30 ms into it, planned in parts; the parts' via-point counts.

    ``fail_points``: a part of that many via points is reported infeasible.
    """
    from jerk_planner.config_files import config_path
    from jerk_planner.core import parts
    from jerk_planner.core.node_requests import roll_poses
    from jerk_planner.core.planner import PlanStatus
    from jerk_planner.core.planner_settings import PlannerSettings
    from jerk_planner.core.poses import ros_parameters
    from jerk_planner.core.problem_file import read_yaml
    from jerk_planner.core.request import MotionState, plan_request
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(
        config_path('stewart_platform.yaml'))))
    cycle = settings.instruction_cycle
    running = plan_request(settings, roll_poses(settings.platform, 0.0, 2.0, 100), cycle=cycle)
    start = MotionState.of_plan(running, 0.03)
    solved = []
    plan_part = parts.plan

    def planned(problem, **kwargs):
        result = plan_part(problem, **kwargs)
        if problem.waypoints.shape[0] == fail_points:
            result = replace(result, status=PlanStatus.INFEASIBLE)
        solved.append((problem.waypoints.shape[0], result))
        return result
    monkeypatch.setattr(parts, 'plan', planned)
    result = plan_request(settings, roll_poses(settings.platform, 0.3, -2.0, 100),
                          start=start, cycle=cycle)
    return settings, result, solved


@pytest.mark.parametrize('span', [None, 1])
def test_from_a_moving_start_the_first_part_spans_three_parts(monkeypatch, span):
    """At the 20 ms cycle, 0.2 s: 4 gaps alone cannot take the start's motion."""
    from jerk_planner.core import parts
    if span is not None:
        monkeypatch.setattr(parts, 'MOVING_START_PARTS', span)
        monkeypatch.setattr(parts, 'MOVING_START_TIME', 0.0)
        monkeypatch.setattr(parts, 'FIRST_GAP_ROOM', 0.0)
    settings, result, solved = _moving_start_parts_request(monkeypatch)
    assert result.feasible and result.converged
    first_points, first = solved[0]
    if span is None:
        assert settings.instruction_cycle == 0.02
        assert first_points == 3 * settings.part_size + 1
        assert first.feasible
    else:
        assert first_points == settings.part_size + 1 and not first.feasible
        assert first.iterations > 60


def test_an_infeasible_long_first_part_falls_back_to_two_parts(monkeypatch):
    from jerk_planner.core import parts
    settings, result, solved = _moving_start_parts_request(
        monkeypatch, fail_points=3 * 4 + 1)
    assert settings.part_size == 4 and result.feasible
    assert [points for points, _ in solved[:3]] == [13, parts.MOVING_START_PARTS * 4 + 1, 5]
    assert solved[1][1].feasible


def test_a_first_part_that_stays_infeasible_stops_merging_and_the_path_is_stretched(
        monkeypatch):
    """
    The first part fails until its gaps are 10 % longer: the path is stretched, not solved whole.

    Merged on to the whole path, one such request spent 24 s in IPOPT, then 14 s on the
    whole path's minimum time.
    """
    from jerk_planner.config_files import config_path
    from jerk_planner.core import parts, request
    from jerk_planner.core.node_requests import roll_poses
    from jerk_planner.core.planner import PlanStatus
    from jerk_planner.core.planner_settings import PlannerSettings
    from jerk_planner.core.poses import ros_parameters
    from jerk_planner.core.problem_file import read_yaml
    from jerk_planner.core.request import MotionState, plan_request
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(
        config_path('stewart_platform.yaml'))))
    cycle = settings.instruction_cycle
    running = plan_request(settings, roll_poses(settings.platform, 0.0, 2.0, 100), cycle=cycle)
    start = MotionState.of_plan(running, 0.03)
    first_parts, plan_part = [], parts.plan

    def planned(problem, **kwargs):
        result = plan_part(problem, **kwargs)
        if np.array_equal(problem.waypoints[0], start.positions):
            gaps = problem.waypoints.shape[0] - 1
            first_parts.append(gaps)
            if problem.execution_time < 1.05 * cycle * gaps:
                result = replace(result, status=PlanStatus.INFEASIBLE)
        return result
    monkeypatch.setattr(parts, 'plan', planned)
    monkeypatch.setattr(request, '_fastest', lambda *args: pytest.fail('whole minimum time'))
    # Delayed, the first part's gaps would be longer as well (its own test is in
    # test_node_requests).
    monkeypatch.setattr(request, 'START_DELAYS', ())
    result = plan_request(settings, roll_poses(settings.platform, 0.3, -2.0, 100),
                          start=start, cycle=cycle)
    assert result.feasible
    assert result.execution_time == pytest.approx(2.2, abs=1e-9)
    assert result.message.startswith('extended T from 2 s to 2.2 s (the nominal times '
                                     'stretched by 1.1, planned in parts)')
    assert max(first_parts) <= parts.MAX_PART_GAPS < 100
    assert first_parts.count(max(first_parts)) == 1
    assert_within_limits_on_samples(result)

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


"""Anchored planning (issue #8): via points kept within a tolerance of their nominal times."""
import dataclasses

from hypothesis import given, settings, strategies as st
from jerk_planner.core.planner import plan, PlanStatus
from jerk_planner.core.planner_settings import PlannerSettings
from jerk_planner.core.problem import Anchoring, Boundary, Limits, Mode, Problem, ProblemError
from jerk_planner.core.request import MotionState, plan_request
from jerk_planner.core.sampling import sample
import numpy as np
import pytest

TOLERANCES = (0.0, 0.002, 0.005, 0.02, np.inf)


def anchored_problem(seed, tolerance=0.0, weight=0.0, **kwargs):
    rng = np.random.default_rng(seed)
    points, joints = int(rng.integers(3, 10)), int(rng.integers(1, 7))
    waypoints = np.cumsum(rng.normal(size=(points, joints)) * 0.1, axis=0)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.4, 1.0, points - 1))])
    limits = Limits([1.5] * joints, [8.0] * joints, [80.0] * joints)
    return Problem(waypoints, limits, anchoring=Anchoring(times, tolerance, weight), **kwargs)


def assert_dense_limits(result):
    samples = sample(result.spline, result.problem.servo_period)
    limits = result.problem.limits
    for values, limit in ((samples.velocities, limits.velocity),
                          (samples.accelerations, limits.acceleration),
                          (samples.jerks, limits.jerk)):
        assert np.all(np.abs(values) <= limit)


def test_tolerance_zero_keeps_every_via_point_at_its_nominal_time():
    problem = anchored_problem(3)
    result = plan(problem)
    assert result.feasible, result.message
    np.testing.assert_allclose(result.real_knot_times, problem.anchoring.nominal_times,
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.spline.positions[[0, 2, -3, -1]],
                               problem.waypoints[[0, 1, -2, -1]], atol=1e-12)
    assert result.to_dict()['max_retiming'] <= 1e-9
    assert_dense_limits(result)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), tolerance=st.sampled_from(TOLERANCES[1:-1]))
def test_anchored_knots_stay_within_tolerance_and_limits(seed, tolerance):
    result = plan(anchored_problem(seed, tolerance))
    if result.feasible:
        assert result.max_retiming <= tolerance + 1e-9
        assert_dense_limits(result)
    else:
        assert 'retiming_tolerance' in result.message
        assert 'limit of joint_' in result.message


@pytest.mark.parametrize('seed', range(8))
def test_larger_tolerance_is_never_worse(seed):
    objectives = []
    for tolerance in TOLERANCES:
        result = plan(anchored_problem(seed, tolerance))
        objectives.append(result.objective if result.feasible else np.inf)
        if result.feasible:
            assert result.max_retiming <= tolerance + 1e-9
    assert np.isfinite(objectives[-1])
    assert np.all(np.diff(objectives) <= 1e-9 * np.abs(objectives[:-1])), objectives


def test_infinite_tolerance_is_the_free_optimum_and_weight_pulls_toward_nominal():
    anchored = anchored_problem(5, np.inf)
    free = dataclasses.replace(anchored, anchoring=None)
    free_plan = plan(free)
    assert plan(anchored).objective == pytest.approx(free_plan.objective, rel=1e-6)
    shifts = []
    for weight in (0.0, 1e2, 1e4, 1e6):
        result = plan(anchored_problem(5, np.inf, weight))
        assert result.feasible
        shifts.append(result.max_retiming)
    assert shifts[0] > 0.05
    assert np.all(np.diff(shifts) < 0)
    assert shifts[-1] < 1e-2


def test_infeasible_anchored_request_names_the_limit_and_a_feasible_stretch():
    problem = anchored_problem(3)
    tight = dataclasses.replace(problem, limits=Limits(problem.limits.velocity,
                                                       problem.limits.acceleration,
                                                       problem.limits.jerk / 40))
    result = plan(tight)
    assert not result.feasible
    assert 'jerk limit' in result.message and 'retiming_tolerance 0 s' in result.message
    scale = result.min_feasible_time / problem.execution_time
    stretched = dataclasses.replace(tight, execution_time=None, anchoring=Anchoring(
        problem.anchoring.nominal_times * scale))
    assert plan(stretched).feasible


@pytest.mark.parametrize('change, message', [
    ({'anchoring': Anchoring([0.0, 1.0])}, 'expected 4 times'),
    ({'mode': Mode.MIN_TIME, 'execution_time': None}, 'need mode fixed_time'),
    ({'execution_time': 9.0}, 'differs from the last nominal time'),
])
def test_bad_anchoring_is_rejected_naming_the_field(change, message):
    problem = Problem(np.arange(4.0)[:, None], Limits([1.0], [1.0], [1.0]),
                      anchoring=Anchoring([0.0, 1.0, 2.0, 3.0]))
    with pytest.raises(ProblemError, match=message):
        dataclasses.replace(problem, **change)


@pytest.mark.parametrize('times, message', [
    ([0.0, 1.0, 1.0], 'must increase'), ([0.5, 1.0, 2.0], 'must start at 0'),
    ([0.0, float('nan'), 1.0], 'non-finite'),
])
def test_bad_nominal_times_are_rejected(times, message):
    with pytest.raises(ProblemError, match=f'nominal_times: {message}'):
        Anchoring(times)


def test_request_with_times_and_a_running_start_is_anchored_after_the_takeover():
    settings = PlannerSettings.from_parameters({
        'joint_names': ['a', 'b'], 'limits.velocity': [1.0, 1.0],
        'limits.acceleration': [8.0, 8.0], 'limits.jerk': [80.0, 80.0],
        'timing': 'anchored', 'retiming_tolerance': 0.002})
    start = MotionState(np.array([0.0, 0.0]), np.array([0.05, -0.02]), np.array([0.1, 0.0]))
    waypoints = np.array([[0.1, 0.0], [0.2, 0.1], [0.25, 0.2]])
    result = plan_request(settings, waypoints, start=start, times=[0.5, 1.0, 1.6])
    assert result.feasible, result.message
    np.testing.assert_allclose(result.problem.anchoring.nominal_times, [0, 0.5, 1.0, 1.6])
    assert result.max_retiming <= 0.002 + 1e-9
    np.testing.assert_allclose(result.samples.velocities[0], start.velocities, atol=1e-12)
    with pytest.raises(ProblemError, match='time_from_start: the first point'):
        plan_request(settings, waypoints, start=start, times=[0.0, 1.0, 1.6])
    with pytest.raises(ProblemError, match='timing: anchored needs nominal times'):
        plan_request(settings, waypoints, start=start)


def test_free_times_from_0_away_from_the_current_position_keep_their_t():
    """A Path stamped 0, 1, 2 s whose first pose is not where the command is: T = 2 s."""
    settings = PlannerSettings.from_parameters({
        'joint_names': ['a', 'b'], 'limits.velocity': [1.0, 1.0],
        'limits.acceleration': [8.0, 8.0], 'limits.jerk': [80.0, 80.0],
        'instruction_cycle': 0.02, 'on_infeasible': 'extend_time'})
    start = MotionState(np.zeros(2), np.zeros(2), np.zeros(2))
    waypoints = np.array([[0.1, 0.0], [0.2, 0.1], [0.25, 0.2]])
    result = plan_request(settings, waypoints, start=start, cycle=0.02, times=[0.0, 1.0, 2.0])
    assert result.feasible, result.message
    assert result.execution_time == pytest.approx(2.0)


def test_infeasible_anchored_request_is_stretched_with_extend_time():
    settings = PlannerSettings.from_parameters({
        'joint_names': ['a'], 'limits.velocity': [1.0], 'limits.acceleration': [2.0],
        'limits.jerk': [5.0], 'timing': 'anchored', 'on_infeasible': 'extend_time'})
    waypoints = np.array([[0.0], [0.5], [1.0]])
    result = plan_request(settings, waypoints, times=[0.0, 0.5, 1.0])
    assert result.feasible, result.message
    assert result.message.startswith('stretched the nominal times from T = 1 s')
    assert result.max_retiming <= 1e-9
    ratio = result.execution_time / 1.0
    np.testing.assert_allclose(result.problem.anchoring.nominal_times, [0, 0.5 * ratio, ratio],
                               atol=1e-3)


def test_timing_parameter_is_validated():
    with pytest.raises(ProblemError, match="timing: expected one of free, anchored, got 'x'"):
        PlannerSettings.from_parameters({'timing': 'x'})
    with pytest.raises(ProblemError,
                       match='retiming_tolerance: must be a number from 0 to 10, got -1.0'):
        PlannerSettings.from_parameters({'retiming_tolerance': -1.0})


def test_boundary_state_is_kept_with_anchoring():
    problem = anchored_problem(7)
    joints = problem.joint_count
    boundary = Boundary(np.full(joints, 0.05), np.zeros(joints), np.zeros(joints),
                        np.full(joints, -0.1))
    result = plan(dataclasses.replace(problem, boundary=boundary))
    assert result.feasible, result.message
    np.testing.assert_allclose(result.spline.velocities[0], 0.05, atol=1e-9)
    np.testing.assert_allclose(result.spline.accelerations[-1], -0.1, atol=1e-9)
    assert result.max_retiming <= 1e-9


def test_an_infeasible_min_time_request_with_extend_time_is_reported_not_stretched():
    """extend_time stretches anchored requests only; a min_time request says why it fails."""
    settings = PlannerSettings.from_parameters({
        'joint_names': ['a'], 'limits.velocity': [0.385], 'limits.acceleration': [3.0],
        'limits.jerk': [40.0], 'on_infeasible': 'extend_time', 'mode': 'min_time'})
    start = MotionState(np.zeros(1), np.array([0.38]), np.array([2.9]))
    result = plan_request(settings, np.array([[0.001]]), start=start)
    assert result.status is PlanStatus.INFEASIBLE, result.message
    assert result.message


def test_a_request_for_where_the_command_already_is_says_so():
    settings = PlannerSettings.from_parameters({
        'joint_names': ['a'], 'limits.velocity': [1.0], 'limits.acceleration': [2.0],
        'limits.jerk': [5.0]})
    here = MotionState(np.array([0.1]), np.zeros(1), np.zeros(1))
    with pytest.raises(ProblemError, match='waypoints: the only waypoint is where the '
                                           'command already is'):
        plan_request(settings, np.array([[0.1]]), start=here)

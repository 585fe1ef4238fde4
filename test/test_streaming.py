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


"""Receding-horizon planning of a pose stream (issue #8)."""

import dataclasses

from jerk_planner.core.problem import Limits
from jerk_planner.core.request import MotionState
from jerk_planner.core.sampling import sampled_peaks
from jerk_planner.core.solvers.sqp import SolverOptions
from jerk_planner.core.streaming import (catch_up, horizon_problem, keeps_catching_up, newest_time,
                                         plan_horizon, run_stream, STREAM_OPTIONS, StreamSettings)
import numpy as np
import pytest

LIMITS = Limits([0.5, 0.5], [4.0, 4.0], [60.0, 60.0])
CYCLE = 0.02


def smooth_stream(count=60):
    """Return a stream that starts and ends at rest with zero acceleration (quintic)."""
    s = np.arange(count) / (count - 1)
    ramp = 10 * s**3 - 15 * s**4 + 6 * s**5
    return np.column_stack([0.03 * ramp, 0.2 * (s * (1 - s))**3])


def abrupt_stream(count=60):
    """Return a sine that starts with a velocity step, which anchoring cannot follow."""
    t = np.arange(count) * CYCLE
    return np.column_stack([0.02 * np.sin(np.pi * t), 0.01 * np.sin(2 * np.pi * t)])


def assert_continuous_within_limits(run, limits=LIMITS):
    samples = run.samples
    assert np.all(sampled_peaks(samples, limits).ratios <= 1)
    period = np.diff(samples.times)
    assert np.allclose(period[:-1], 1e-3) and 0 < period[-1] <= 1e-3 + 1e-12
    # C2 across every switch: acceleration changes at most by jerk limit * dt per step,
    # velocity and position follow from it without jumps.
    steps = np.abs(np.diff(samples.accelerations, axis=0)) / period[:, None]
    assert np.all(steps <= limits.jerk * (1 + 1e-6))
    assert np.all(np.abs(np.diff(samples.velocities, axis=0)) <= limits.acceleration * 1e-3
                  * (1 + 1e-6))
    for result in run.plans:
        steps = result.execution_time / 1e-3
        assert abs(steps - round(steps)) < 1e-9, result.message
    for k in range(1, len(run.plans)):
        before, after = run.plans[k - 1].spline.ppoly(), run.plans[k].spline.ppoly()
        offset = run.takeovers[k] - run.takeovers[k - 1]
        for order in range(3):
            np.testing.assert_allclose(after(0.0, order), before(offset, order), atol=1e-9)


@pytest.mark.parametrize('horizon', [2, 4])
def test_anchored_stream_passes_every_point_on_time_and_stays_c2(horizon):
    points = smooth_stream()
    stream = StreamSettings(CYCLE, horizon, lead=0.01)
    run = run_stream(points, stream, LIMITS)
    assert run.dropped == 0 and run.stalls == 0
    assert np.all(np.abs(run.lateness) < 1e-9)
    assert_continuous_within_limits(run)
    due = np.round((np.arange(points.shape[0]) * CYCLE + stream.delay) * 1000).astype(int)
    np.testing.assert_allclose(run.samples.positions[due[1:]], points[1:], atol=1e-9)
    np.testing.assert_allclose(run.samples.velocities[-1], 0, atol=1e-12)


def test_stream_with_a_velocity_step_falls_behind_and_catches_up():
    points = abrupt_stream()
    stream = StreamSettings(CYCLE, 3, lead=0.01)
    run = run_stream(points, stream, LIMITS)
    assert run.stalls == 0
    assert run.lateness.max() > 0
    assert_continuous_within_limits(run)
    due = np.round((np.arange(points.shape[0]) * CYCLE + stream.delay) * 1000).astype(int)
    middle = slice(points.shape[0] // 2, -5)
    np.testing.assert_allclose(run.samples.positions[due[middle]], points[middle], atol=1e-6)


@pytest.mark.parametrize('arguments, message', [
    ((0.0, 3, 0.01), 'cycle: must be a positive'), ((0.02, 1, 0.01), 'horizon: must be'),
    ((0.02, 3, 0.05), 'lead: must be in'),
])
def test_bad_stream_settings_are_rejected(arguments, message):
    with pytest.raises(ValueError, match=message):
        StreamSettings(*arguments)


def _behind():
    """Return a horizon whose start is at rest 10 mm short of a stream moving on."""
    points = smooth_stream()[20:31]
    stream = StreamSettings(CYCLE, 8, lead=0.05)
    start = MotionState(points[0] - [0.01, 0.0], np.zeros(2), np.zeros(2))
    arrivals = np.arange(points.shape[0]) * CYCLE
    return horizon_problem(points, arrivals, arrivals[-1] + stream.lead, start, stream,
                           LIMITS), points


def test_a_command_that_fell_behind_catches_up_in_milliseconds_under_a_deadline():
    problem, points = _behind()
    caught_up = catch_up(problem)
    assert caught_up.feasible and caught_up.solver == 'evaluated'
    assert caught_up.message.startswith('caught up: the newest point at ')
    np.testing.assert_allclose(caught_up.spline.positions[-1], points[-1], atol=1e-12)
    np.testing.assert_allclose(caught_up.spline.velocities[0], 0, atol=1e-12)
    steps = caught_up.execution_time / 1e-3
    assert abs(steps - round(steps)) < 1e-9
    assert caught_up.execution_time >= problem.anchoring.nominal_times[-1] - 1e-12
    # Under a deadline (the node's) it is the answer; offline the optimising fallbacks run,
    # and the catch-up is kept where they reach the newest point later.
    timed = plan_horizon(problem, STREAM_OPTIONS.within(60.0))
    assert timed.feasible and timed.message.startswith('caught up')
    offline = plan_horizon(problem, STREAM_OPTIONS)
    assert offline.feasible and offline.execution_time <= timed.execution_time + 1e-9


def test_the_catch_up_is_the_answer_where_the_optimising_fallbacks_fail(monkeypatch):
    import jerk_planner.core.streaming as streaming
    problem, _ = _behind()
    failing = SolverOptions(max_iterations=0, diagnose_infeasible=False, formulation='reduced')
    monkeypatch.setattr(streaming, 'plan', lambda problem, **kw: dataclasses.replace(
        streaming.evaluate(problem, np.full(problem.interval_count, 1e-3)),
        status=streaming.PlanStatus.INFEASIBLE))
    result = plan_horizon(problem, failing)
    assert result.feasible and result.message.startswith('caught up')


def test_a_running_catch_up_is_kept_until_it_reaches_the_stream():
    problem, _ = _behind()
    running = catch_up(problem)
    arrival = newest_time(running)
    later = catch_up(problem)
    assert keeps_catching_up(running, 0.0, later, CYCLE)
    assert not keeps_catching_up(running, 0.0, later, arrival + 1e-3)
    following = dataclasses.replace(later, message='fixed_time T=0.2 s')
    assert not keeps_catching_up(running, 0.0, following, CYCLE)


def test_stream_messages_name_the_joints_and_the_parameters():
    from jerk_planner.core.planner_settings import PlannerSettings
    from jerk_planner.core.problem import ProblemError
    points = smooth_stream()[:6]
    stream = StreamSettings(CYCLE, 8, lead=0.05)
    start = MotionState(points[0], np.zeros(2), np.zeros(2))
    arrivals = np.arange(points.shape[0]) * CYCLE
    problem = horizon_problem(points, arrivals, arrivals[-1] + stream.lead, start, stream,
                              LIMITS, joint_names=('leg_1', 'leg_2'))
    assert problem.joint_names == ('leg_1', 'leg_2')
    with pytest.raises(ProblemError, match=r'^stream.lead_time: 0.1 s is more than '
                                           r'stream.horizon - 1 = 2 instruction cycles'):
        PlannerSettings.from_parameters({'instruction_cycle': 0.02, 'stream.horizon': 3,
                                         'stream.lead_time': 0.1})

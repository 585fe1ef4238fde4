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
Receding-horizon planning of a pose stream (issue #8).

A new via point arrives every instruction cycle: point k arrives at about ``k * cycle`` and
is due ``delay = horizon * cycle`` after its arrival. On every arrival a new plan
takes over ``lead`` seconds later from the state (position, velocity, acceleration) that
the running plan commands then, so the command stays C2 across every switch. It runs
through the points still due after the takeover, each anchored at its due time (within
``retiming_tolerance``), and ends at the newest point with the stream's velocity and
acceleration there, estimated by second-order backward differences (at rest at the end
of the stream). The command lags the stream by exactly ``delay``.

Every plan ends with a stop at rest appended (:func:`with_stop`), so a command whose
stream ends or whose next plan never comes brakes smoothly instead of halting. A plan
that cannot meet the limits is dropped and the running one continues; it reaches its
newest point ``horizon - 1`` cycles after the next takeover, so up to ``horizon - 2``
plans in a row may fail before the command brakes (a stall).
"""

from dataclasses import dataclass, replace
import itertools
import time

import numpy as np

from .parts import join_plans
from .planner import anchored_intervals, evaluate, Plan, plan, PlanStatus
from .problem import Anchoring, Boundary, Limits, Mode, Problem
from .request import MotionState
from .sampling import sample_times, Samples
from .solvers.sqp import SolverOptions

#: Estimated end velocity and acceleration are capped at this share of their limits.
END_STATE_CAP = 0.9
#: Solver settings for one horizon: small problems, and a late answer is a useless one.
#: The reduced SLSQP, whose 60-iteration cap suits them: IPOPT's minimum-time fallback
#: needs 50-200 iterations, and with it the velocity-step stream did not catch up (tested).
STREAM_OPTIONS = SolverOptions(diagnose_infeasible=False, max_iterations=60,
                               activation_rounds=3, formulation='reduced')
#: A horizon exceeding a limit by more than this factor at its due times is not solved
#: anchored (moving the knots gained at most 1.4 x in the measured cases) but stretched at once.
HOPELESS_RATIO = 2.0
#: A catch-up plan's duration grows by this factor per try, from the newest point's due time.
CATCH_UP_STRETCH = 1.25
#: How a catch-up plan's message starts.
CAUGHT_UP = 'caught up:'
#: Durations tried for a catch-up plan: up to 1.25^24 (about 200) x the due time.
CATCH_UP_TRIES = 24
#: Durations tried for a stop, in multiples of the estimated braking time.
STOP_STRETCHES = (1.0, 1.5, 2.0, 3.0, 4.0)
#: Shares of a stop's duration between its start, its two virtual knots and its end.
STOP_SHARES = np.full(3, 1 / 3)


@dataclass(frozen=True)
class StreamSettings:
    """
    How a stream is planned.

    Attributes
    ----------
    cycle : float
        Instruction cycle: time between consecutive points of the stream, s.
    horizon : int
        H, the number of cycles by which the command lags the stream (>= 2).
    lead : float
        Time from a point's arrival to the takeover of the plan that includes it, s; more
        than the planning time, and at most ``horizon - 1`` cycles, so that the newest
        point is still ahead at the takeover.
    retiming_tolerance : float
        Largest shift of a via point from its due time, s.

    """

    cycle: float
    horizon: int
    lead: float
    retiming_tolerance: float = 0.0

    def __post_init__(self):
        if not (self.cycle > 0 and np.isfinite(self.cycle)):
            raise ValueError(f'cycle: must be a positive number of seconds, got {self.cycle!r}')
        if not (isinstance(self.horizon, int) and self.horizon >= 2):
            raise ValueError(f'horizon: must be an integer >= 2 cycles, got {self.horizon!r}')
        if not (0 < self.lead <= self.delay - self.cycle + 1e-12):
            raise ValueError(f'lead: must be in (0, (horizon - 1) cycles = '
                             f'{self.delay - self.cycle:g} s], got {self.lead!r}')

    @property
    def delay(self) -> float:
        return self.horizon * self.cycle

    @property
    def window(self) -> int:
        """Points a horizon plan can need: the horizon, plus two for the end velocity."""
        return self.horizon + 3


def end_state(points, index, cycle, limits: Limits, final: bool):
    """Velocity and acceleration of the stream at point ``index`` (backward differences)."""
    zeros = np.zeros(points.shape[1])
    if final or index == 0:
        return zeros, zeros
    back = points[max(index - 2, 0):index + 1]
    if back.shape[0] == 2:
        velocity = (back[1] - back[0]) / cycle
        acceleration = zeros
    else:
        velocity = (3 * back[2] - 4 * back[1] + back[0]) / (2 * cycle)
        acceleration = (back[2] - 2 * back[1] + back[0]) / cycle**2
    return (np.clip(velocity, -END_STATE_CAP * limits.velocity, END_STATE_CAP * limits.velocity),
            np.clip(acceleration, -END_STATE_CAP * limits.acceleration,
                    END_STATE_CAP * limits.acceleration))


def horizon_problem(points, arrivals, takeover, start: MotionState,
                    stream: StreamSettings, limits: Limits, servo_period=0.001,
                    min_interval=0.001, final=False, joint_names=()) -> Problem | None:
    """
    Build the anchored problem of the plan that takes over at ``takeover``.

    ``points`` are the stream's latest points, shape (k, N), and ``arrivals`` their arrival
    times (s, the clock of ``takeover``); each is due ``delay`` after its arrival. The
    newest point ends the plan. None when no point is due late enough after the takeover.
    ``joint_names`` name the joints in its messages.
    """
    index = points.shape[0] - 1
    due = np.asarray(arrivals, dtype=float) + stream.delay - takeover
    ahead = np.flatnonzero(due >= 2 * min_interval + 1e-12)
    if ahead.size == 0:
        return None
    velocity, acceleration = end_state(points, index, stream.cycle, limits, final)
    waypoints = np.vstack([start.positions, points[ahead]])
    times = np.concatenate([[0.0], np.round(due[ahead] / servo_period) * servo_period])
    boundary = Boundary(start.velocities, start.accelerations, velocity, acceleration)
    return Problem(waypoints, limits, boundary=boundary, min_interval=min_interval,
                   servo_period=servo_period, joint_names=joint_names,
                   anchoring=Anchoring(times, stream.retiming_tolerance))


@dataclass(frozen=True)
class StreamRun:
    """
    The command a stream produced, and how its plans went.

    Attributes
    ----------
    samples : Samples
        The executed command at the servo period, from the first arrival (t = 0).
    takeovers : ndarray
        Start time of every executed plan, s.
    plans : tuple of Plan
        The executed plans, in order.
    solve_times : ndarray
        Wall time of every planning call, s.
    dropped : int
        Plans that were not feasible (the running plan continued).
    stalls : int
        Times the command passed a plan's newest point (and began its stop) before the
        next plan took over.
    delay : float
        Nominal lag of the command behind the stream, s.
    lateness : ndarray
        For every executed plan, how much later than due it reaches its newest point, s
        (0 when anchored; positive while the command catches up).

    """

    samples: Samples
    takeovers: np.ndarray
    plans: tuple
    solve_times: np.ndarray
    dropped: int
    stalls: int
    delay: float
    lateness: np.ndarray


def run_stream(points, stream: StreamSettings, limits: Limits, servo_period=0.001,
               min_interval=0.001, options: SolverOptions = STREAM_OPTIONS) -> StreamRun:
    """Plan a whole stream point by point as it would arrive, and execute the plans."""
    points = np.asarray(points, dtype=float)
    zeros = np.zeros(points.shape[1])
    pieces = []
    solve_times = []
    lateness = []
    dropped = 0
    steps = int(round(stream.lead / servo_period))
    for index in range(1, points.shape[0]):
        takeover = round((index * stream.cycle) / servo_period + steps) * servo_period
        if pieces:
            start_time, running = pieces[-1]
            start = MotionState.of_plan(running, takeover - start_time)
        else:
            start = MotionState(points[0], zeros, zeros)
        first = max(index + 1 - stream.window, 0)
        problem = horizon_problem(points[first:index + 1],
                                  np.arange(first, index + 1) * stream.cycle, takeover, start,
                                  stream, limits, servo_period, min_interval,
                                  final=index == points.shape[0] - 1)
        if problem is None:
            continue
        started = time.perf_counter()
        result = with_stop(plan_horizon(problem, options), options)
        solve_times.append(time.perf_counter() - started)
        if result.feasible:
            pieces.append((takeover, result))
            lateness.append(takeover + newest_time(result)
                            - (index * stream.cycle + stream.delay))
        else:
            dropped += 1
    samples, stalls = _executed(pieces, points[0], servo_period)
    return StreamRun(samples, np.array([t for t, _ in pieces]),
                     tuple(p for _, p in pieces), np.array(solve_times), dropped, stalls,
                     stream.delay, np.array(lateness))


def plan_horizon(problem: Problem, options: SolverOptions = STREAM_OPTIONS) -> Plan:
    """
    Plan anchored, with fallbacks for a stream the limits cannot follow on time.

    Failing anchored, let the buffered points move in time (only the newest stays due at
    T); failing that, reach the newest point as early as the limits allow, which is later
    than due (the command falls behind and catches up later); failing that too, also end
    at rest there. When the spline at the due times exceeds a limit by more than
    :data:`HOPELESS_RATIO`, moving the knots cannot help, so the anchored solve is skipped,
    and the evaluated :func:`catch_up` is found first. With a deadline (the node's) it is
    the answer at once: the optimising fallbacks need 0.1-1.5 s for such a horizon, so
    they ran out of time and the horizon was dropped. Without one (offline) they run, and
    the catch-up is the answer where they fail or reach the newest point later (an
    unconverged minimum time can end several times longer). Past the options' deadline no
    further fallback is tried.
    """
    ratio = float(evaluate(problem, anchored_intervals(problem)).peaks.ratios.max())
    caught_up = None
    if ratio > HOPELESS_RATIO:
        reason = f'at the due times a limit is exceeded {ratio:.3g} x'
        caught_up = catch_up(problem)
        if caught_up is not None and options.deadline is not None:
            return replace(caught_up, message=f'{caught_up.message} (anchored: {reason})')
    else:
        anchored = plan(problem, options=options)
        if anchored.feasible or options.should_stop:
            return anchored
        reason = anchored.message

    def answer(result):
        if caught_up is not None and (not result.feasible
                                      or caught_up.execution_time < result.execution_time):
            result = caught_up
        return replace(result, message=f'{result.message} (anchored: {reason})')

    free = plan(replace(problem, anchoring=replace(problem.anchoring, tolerance=np.inf)),
                options=options)
    if free.feasible or options.should_stop:
        return answer(free)
    late = replace(problem, mode=Mode.MIN_TIME, execution_time=None, anchoring=None)
    result = plan(late, options=options)
    if not (result.feasible or problem.boundary.is_at_rest or options.should_stop):
        zeros = np.zeros(problem.joint_count)
        result = plan(replace(late, boundary=replace(
            late.boundary, end_velocity=zeros, end_acceleration=zeros)), options=options)
    return answer(result)


def catch_up(problem: Problem) -> Plan | None:
    """
    Reach the newest point as soon as an evaluated spline allows, or None if none does.

    For a command that has fallen behind its stream (a dropped plan, a first pose away from
    the platform, a gap): the spline from the start state straight to the newest point,
    ending with the stream's velocity and acceleration there, at fixed
    :data:`STOP_SHARES` of its duration, is evaluated without optimising (about a
    millisecond each) for durations from the newest point's due time up by
    :data:`CATCH_UP_STRETCH` per try. The command then reaches the newest point late, but
    moving with the stream. The optimising fallbacks of :func:`plan_horizon` often catch
    up sooner, but need 0.1-1.5 s for such a horizon: under the node's deadline they
    failed, and every horizon after the first late one was dropped.
    """
    period = problem.servo_period
    due = float(problem.anchoring.nominal_times[-1])
    newest = replace(problem, waypoints=problem.waypoints[[0, -1]], anchoring=None)
    duration = max(np.ceil(due / period), 3) * period
    for _ in range(CATCH_UP_TRIES):
        attempt = evaluate(replace(newest, execution_time=duration), duration * STOP_SHARES)
        if attempt.feasible:
            return replace(attempt, message=f'{CAUGHT_UP} the newest point at {duration:g} s, '
                                            f'{duration - due:.3g} s after it is due')
        duration = np.ceil(duration * CATCH_UP_STRETCH / period) * period
    return None


def is_catch_up(result: Plan) -> bool:
    """Whether a horizon plan is a :func:`catch_up` (with or without its stop)."""
    return result.message.startswith(CAUGHT_UP)


def keeps_catching_up(running: Plan, running_start: float, result: Plan,
                      takeover: float) -> bool:
    """
    Whether a new catch-up should not replace a running one that has not yet caught up.

    Each catch-up reaches the newest point as soon as its evaluated spline allows, from
    the state at its takeover; replacing one by the next every cycle keeps the command
    that far behind for good (a stream starting 1 deg from the platform stayed 0.35 s
    behind for 2 s), since every plan aims as far ahead again. So a running catch-up is
    kept until it reaches its newest point (``running_start``, ``takeover``: s, one
    clock), and only a plan that follows the stream again replaces it earlier.
    """
    return (is_catch_up(result) and is_catch_up(running)
            and running_start + newest_time(running) > takeover + 1e-9)


def with_stop(result: Plan, options: SolverOptions = STREAM_OPTIONS) -> Plan:
    """
    Append a stop to a horizon plan that ends in motion, so that it ends at rest.

    If no newer plan takes over, the command then brakes smoothly past the plan's last
    point instead of halting in one servo period. The stop goes to the point that a linear
    deceleration would reach, in about twice the braking time (longer if the limits need
    it): first as the spline at fixed :data:`STOP_SHARES` of that time, evaluated without
    optimising (a fraction of a millisecond, and only a fallback motion), then, if no
    duration works that way, as the jerk-optimal plan. Returns an infeasible plan when no
    stop is found.
    """
    spline, problem = result.spline, result.problem
    velocity, acceleration = spline.velocities[-1], spline.accelerations[-1]
    if not result.feasible or not (np.any(velocity) or np.any(acceleration)):
        return result
    limits = problem.limits
    braking = np.max(2 * np.abs(velocity) / limits.acceleration + 2 * np.sqrt(
        np.abs(velocity) / limits.jerk) + np.abs(acceleration) / limits.jerk)
    period = problem.servo_period
    stops = [_stop_problem(result, max(np.ceil(braking * stretch / period), 3) * period)
             for stretch in STOP_STRETCHES]
    candidates = itertools.chain(
        (evaluate(stop, stop.execution_time * STOP_SHARES) for stop in stops),
        (plan(stop, options=options) for stop in stops[::2]))
    for stop in candidates:
        if stop.feasible:
            return join_plans(problem, [result, stop], time.perf_counter() - result.solve_time_s,
                              provenance=result)
    return replace(result, status=PlanStatus.INFEASIBLE,
                   message=f'no stop at rest found after: {result.message}')


def _stop_problem(result: Plan, duration: float) -> Problem:
    """From the end state of ``result`` to rest in ``duration`` s, at the linear-braking point."""
    spline, problem = result.spline, result.problem
    velocity, acceleration = spline.velocities[-1], spline.accelerations[-1]
    zeros = np.zeros(problem.joint_count)
    target = spline.positions[-1] + velocity * duration / 2
    return Problem(np.vstack([spline.positions[-1], target]), problem.limits,
                   execution_time=duration,
                   boundary=Boundary(velocity, acceleration, zeros, zeros),
                   min_interval=problem.min_interval, servo_period=problem.servo_period,
                   joint_names=problem.joint_names)


def newest_time(result: Plan) -> float:
    """Time of a horizon plan's newest point: the knot after its second virtual one, s."""
    return float(result.spline.times[result.virtual_knots[1] + 1])


def _executed(pieces, first_point, period):
    """Sample the command on the servo grid: each plan from its takeover to the next one."""
    end = pieces[-1][0] + pieces[-1][1].execution_time if pieces else period
    grid = sample_times(end, period)
    columns = [np.tile(first_point, (grid.size, 1))] + [
        np.zeros((grid.size, first_point.size)) for _ in range(3)]
    stalls = 0
    for number, (takeover, result) in enumerate(pieces):
        until = pieces[number + 1][0] if number + 1 < len(pieces) else np.inf
        if takeover + newest_time(result) < until - 1e-9:
            stalls += number + 1 < len(pieces)
        window = (grid >= takeover - 1e-9) & (grid < until - 1e-9)
        local = np.clip(grid[window] - takeover, 0, result.execution_time)
        poly = result.spline.ppoly()
        inside = grid[window] - takeover <= result.execution_time + 1e-9
        for column, order in zip(columns, range(4)):
            values = poly(local, order)
            if order:
                values[~inside] = 0
            column[window] = values
    return Samples(grid, *columns), stalls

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
One planning request as the planner node sees it.

Joint-space waypoints, an optional total time, and the state the running plan commands
when the new plan takes over.

ROS-free: the node only turns messages into these arrays and the result back into
messages. Every returned plan has been verified on its servo-period samples, and for a
platform also against the stroke range.
"""

from dataclasses import dataclass, replace
import math
import time

import numpy as np

from .parts import nominal_times, plan_in_parts, shortest_first_gap_time
from .planner import evaluate, Plan, plan, PlanStatus, proportional_intervals, scaled_feasible_time
from .problem import (Anchoring, Boundary, check_travel_time, check_waypoints, Mode, Problem,
                      ProblemError)
from .solvers.policy import minimum_time_first
from .solvers.sqp import SolverOptions
from .stewart import outside_stroke_range


class NothingToPlan(ProblemError):
    """The request's only waypoint is where the command already is (at the takeover)."""


@dataclass(frozen=True)
class MotionState:
    """Position, velocity and acceleration of every joint, shape (N,) each, SI."""

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    @classmethod
    def of_plan(cls, result: Plan, offset: float) -> 'MotionState':
        """Return what a plan commands ``offset`` s after its start (held after its end)."""
        if offset >= result.execution_time:
            end = result.spline
            return cls(end.positions[-1].copy(), end.velocities[-1].copy(),
                       end.accelerations[-1].copy())
        poly = result.spline.ppoly()
        offset = max(offset, 0.0)
        return cls(poly(offset), poly(offset, 1), poly(offset, 2))


def check_request(settings, waypoints, duration=None, times=None,
                  time_field='time_from_start') -> np.ndarray:
    """
    Check a request before it is acknowledged and planned; return its waypoints.

    Raises ProblemError naming the field: waypoints that are not finite, too many,
    repeated, beyond a platform's stroke range, or too far apart to travel within
    ``settings.max_execution_time``; a T (``duration``, or the last of ``times``) beyond
    it, named ``time_field`` (where the request's times came from).
    """
    waypoints = check_waypoints(waypoints, settings.max_waypoints)
    if waypoints.shape[1] != len(settings.joint_names):
        raise ProblemError(f'waypoints: expected {len(settings.joint_names)} values per '
                           f'waypoint (joint_names), got {waypoints.shape[1]}')
    geometry = settings.platform
    if geometry is not None:
        outside = outside_stroke_range(geometry, waypoints)
        if outside is not None:
            index, leg, name, bound = outside
            raise ProblemError(f'waypoints[{index}]: {settings.joint_names[leg]} stroke '
                               f'{waypoints[index, leg]:.6g} m is beyond {name} {bound:g} m')
    longest = settings.max_execution_time
    last = max(duration or 0.0, 0.0 if times is None else float(times[-1]))
    if last > longest:
        raise ProblemError(f'{time_field}: the last waypoint is due at {last:g} s, beyond '
                           f'max_execution_time {longest:g} s')
    check_travel_time(waypoints, settings.limits.velocity, settings.joint_names, longest)
    return waypoints


def _round_up(duration, period):
    return math.ceil(duration / period - 1e-9) * period


def _nominal_times(waypoint_count, times, cycle, prepended, period):
    """Nominal via-point times from 0, rounded to the servo period; None if none given."""
    if times is not None:
        times = np.asarray(times, dtype=float)
        if times.shape != (waypoint_count,) or not np.all(np.isfinite(times)):
            raise ProblemError(f'time_from_start: expected {waypoint_count} finite times, got '
                               f'{times.tolist()}')
        if prepended:
            if times[0] <= 0:
                raise ProblemError('time_from_start: the first point is not the current '
                                   f'position, so its time must be > 0, got {times[0]:g} s')
            times = np.concatenate([[0.0], times])
        times = times - times[0]
    elif cycle:
        times = np.arange(waypoint_count + prepended) * cycle
    else:
        return None
    times = np.round(times / period) * period
    gaps = np.diff(times)
    if np.any(gaps <= 0):
        index = int(np.flatnonzero(gaps <= 0)[0])
        raise ProblemError(f'time_from_start: times must increase by at least the servo '
                           f'period, point {index + 1} is at {times[index + 1]:g} s')
    return times


def plan_request(settings, waypoints, requested_time=None, start: MotionState = None,
                 options: SolverOptions = SolverOptions(), cycle=None, times=None) -> Plan:
    """
    Plan joint-space waypoints with the node's settings.

    Parameters
    ----------
    settings : PlannerSettings
        The node's validated parameters.
    waypoints : ndarray, shape (m, N)
        Via points, SI.
    requested_time : float, optional
        T in s for this request; ``settings.execution_time`` otherwise.
    start : MotionState, optional
        The commanded state when this plan takes over. It becomes the first via point and
        the start velocity and acceleration, so the command stays C2 across the switch
        (dropped as a via point when the first waypoint already is that position).
    options : SolverOptions
        Solver settings; ``settings.solver_time_budget`` (when > 0) sets their deadline.
    cycle : float, optional
        Nominal time between consecutive waypoints, s; then T is (m - 1) cycles and a
        plan in parts keeps every junction at its nominal time.
    times : ndarray, shape (m,), optional
        Nominal time of every waypoint in s (a JointTrajectory's time_from_start, a Path's
        stamps), relative to the takeover; overrides ``cycle``. With ``settings.timing``
        ``anchored``, the plan keeps every via point within ``retiming_tolerance`` of it.
        When the first waypoint is not the current position, it must be due after 0 s;
        with free timing, times starting at 0 then only give T (the last time). A first
        waypoint due after 0 s that already is the current position is held until then.

    Returns
    -------
    Plan
        ``OK`` and verified, or not ``OK`` with the reason in its message. With
        ``on_infeasible = extend_time`` an infeasible T is replaced by the minimum
        feasible T, and the message says so. Its ``solve_time_s`` and ``iterations`` are
        the whole request's, every solve it took included (a minimum time solved first,
        then the fixed T).

    """
    started = time.perf_counter()
    if settings.solver_time_budget:
        options = options.within(settings.solver_time_budget)
    waypoints = check_request(settings, waypoints, requested_time, times)
    zeros = np.zeros(waypoints.shape[1])
    boundary = Boundary(zeros, zeros, zeros, zeros)
    prepended = False
    if start is not None:
        boundary = replace(boundary, start_velocity=start.velocities,
                           start_acceleration=start.accelerations)
        if not np.allclose(waypoints[0], start.positions, rtol=0, atol=1e-12):
            waypoints = np.vstack([start.positions, waypoints])
            prepended = True
    if waypoints.shape[0] < 2 and start is not None:
        raise NothingToPlan('waypoints: the only waypoint is where the command already is '
                            '(a replan after the plan reached it): nothing to plan')
    if waypoints.shape[0] < 2:
        raise ProblemError('waypoints: need at least 2 via points (or 1 after the current '
                           'position)')
    if prepended and times is not None and times[0] <= 0 and settings.timing != 'anchored':
        requested_time, times, cycle = float(times[-1]), None, None
    if not prepended and times is not None and times[0] > 0:
        waypoints = np.vstack([waypoints[:1], waypoints])
        prepended = True
    times = _nominal_times(waypoints.shape[0] - prepended, times, cycle, prepended,
                           settings.servo_period)
    anchoring = None
    if settings.timing == 'anchored':
        if times is None:
            raise ProblemError('timing: anchored needs nominal times: give every point a '
                               'time_from_start, send a Path, or set instruction_cycle')
        if settings.mode is not Mode.FIXED_TIME:
            raise ProblemError(f'timing: anchored needs mode fixed_time, got '
                               f'{settings.mode.value}')
        ends = settings.retiming_free_ends
        tolerance = np.where((times < ends) | (times > times[-1] - ends), np.inf,
                             settings.retiming_tolerance)
        anchoring = Anchoring(times, tolerance, settings.retiming_weight)
    elif times is not None and settings.mode is Mode.FIXED_TIME:
        anchoring = Anchoring(times, tolerance=math.inf)
    if times is not None:
        requested_time = float(times[-1])
    duration = _round_up(requested_time or settings.execution_time, settings.servo_period)
    if anchoring is not None:
        duration = anchoring.duration
    problem = Problem(waypoints, settings.limits, mode=settings.mode,
                      execution_time=duration if settings.mode is Mode.FIXED_TIME else None,
                      boundary=boundary, weights=settings.weights,
                      min_interval=settings.min_interval, servo_period=settings.servo_period,
                      joint_names=settings.joint_names, anchoring=anchoring,
                      max_execution_time=settings.max_execution_time)
    if (settings.on_infeasible == 'extend_time' and settings.timing != 'anchored'
            and problem.mode is Mode.FIXED_TIME):
        result = _plan_or_extend(problem, settings, options, times)
    else:
        result = _solve(problem, settings, options, times)
        if (result.status is PlanStatus.INFEASIBLE and settings.on_infeasible == 'extend_time'
                and settings.timing == 'anchored'):
            result = _stretched(problem, settings, options, result)
    return replace(check_strokes(result, settings), solve_time_s=time.perf_counter() - started)


def _stretched(problem, settings, options, result):
    """Stretch an infeasible anchored request's nominal times until its limits hold."""
    duration = problem.execution_time
    extended = _round_up(result.min_feasible_time or duration * 1.05, settings.servo_period)
    while True:
        scale = extended / duration
        period = settings.servo_period
        anchoring = replace(problem.anchoring, nominal_times=np.round(
            problem.anchoring.nominal_times * scale / period) * period)
        retry = _solve(replace(problem, execution_time=anchoring.duration, anchoring=anchoring),
                       settings, options, anchoring.nominal_times)
        if retry.feasible or scale > 4:
            break
        extended = _round_up(extended * 1.05, settings.servo_period)
    return replace(retry, message=f'stretched the nominal times from T = {duration:g} s to '
                                  f'{anchoring.duration:g} s: {retry.message}',
                   min_feasible_time=anchoring.duration)


def _in_parts(problem, settings) -> bool:
    """Whether ``problem`` is planned in parts (``settings.part_size``, paper Eq. 11-12)."""
    gaps = problem.waypoints.shape[0] - 1
    return bool(settings.part_size and gaps > settings.part_size
                and problem.mode is Mode.FIXED_TIME)


def _solve(problem, settings, options, times, start=None):
    """Plan whole or in parts; ``start``: intervals (s) that start a whole, unanchored plan."""
    if _in_parts(problem, settings):
        return plan_in_parts(problem, settings.part_size, times, options)
    if problem.anchoring is not None:
        start = None
    return plan(problem, initial_intervals=start, options=options)


def _plan_or_extend(problem, settings, options, times):
    """
    Plan a fixed-time request, or at its minimum feasible T where its own T is too short.

    A short request (:func:`.solvers.policy.minimum_time_first`) whose T is below the one at
    which the time-scaled proportional shape (paper Eq. 20) meets every limit may well be
    infeasible, so its minimum time is solved first: an infeasible request then costs that
    solve and one fixed-time solve, not a failed solve at its own T as well (a 20 ms
    instruction cycle with ``extend_time``). Otherwise the minimum time is solved only
    after a failed solve; a path planned in parts from a moving start is first delayed
    (:data:`START_DELAYS`), then stretched in time (:data:`PART_STRETCHES`).
    """
    free = replace(problem, anchoring=None)
    fastest = None
    if minimum_time_first(problem, scaled_feasible_time(free, proportional_intervals(free))):
        fastest = _fastest(free, options)
        if fastest.feasible and fastest.execution_time > problem.execution_time:
            return _extended(free, settings, options, fastest)
    # The minimum-time intervals start the solve where they are known: plan() would solve
    # the minimum time again for its start below the shape's T.
    result = _solve(problem, settings, replace(options, diagnose_infeasible=False), times,
                    None if fastest is None or not fastest.feasible
                    else fastest.spline.intervals)
    earlier = 0 if fastest is None else fastest.iterations
    if result.status is not PlanStatus.INFEASIBLE:
        return replace(result, iterations=earlier + result.iterations)
    result = _delayed_in_parts(problem, settings, options, times, result)
    if result.feasible:
        return result
    result = _stretched_in_parts(problem, settings, options, times, result)
    if result.feasible:
        return result
    if fastest is None:
        fastest = _fastest(free, options)
    if not fastest.feasible:
        return replace(result, iterations=result.iterations + fastest.iterations,
                       message=f'{result.message}; no feasible T found to extend '
                               f'to: {fastest.message}')
    extended = _extended(free, settings, options, fastest)
    return replace(extended, iterations=result.iterations + extended.iterations)


#: Delays of every via point but the start tried, in turn, for a path planned in parts from
#: a moving start that is infeasible at its own timing, as multiples of the time its first
#: gap lacks (:func:`_first_gap_shortfall`). A replan's path can start where the running
#: plan is not: 100-pose rolls taking over 0.1 s into a 4-pose plan, their first waypoint
#: 5-7 mm away and due 20 ms after the takeover. IPOPT then found the first part
#: infeasible merged up to :data:`.parts.MAX_PART_GAPS` gaps (0.8 s), and every stretch of
#: the nominal times too; the whole path's minimum time and its plan at T, which keeps the
#: via points' times to 1.5 s only, took 6-15 s, one with no plan at all. Delayed by the
#: shortfall the path was planned in parts in 0.4-0.9 s, 0.11-0.15 s later than asked,
#: its timing kept.
START_DELAYS = (1.0, 2.0, 4.0)


def _first_gap_shortfall(problem, times) -> float:
    """
    Return how much longer (s) the first gap needs than its nominal time, a cycle at least.

    The need is the gap's shortest rest-to-rest time (:func:`.parts.shortest_first_gap_time`).
    """
    gap = times[1] - times[0]
    return max(shortest_first_gap_time(problem) - gap, gap)


def _delayed_in_parts(problem, settings, options, times, failed):
    """
    Return the first feasible plan in parts with its via points delayed (:data:`START_DELAYS`).

    Only a path planned in parts from a moving start is delayed (``times`` None: its paper
    Eq. 20 shares); otherwise ``failed`` itself, as :func:`_retimed_in_parts` returns it.
    """
    if not _in_parts(problem, settings) or problem.boundary.starts_at_rest:
        return failed
    if times is None:
        times = nominal_times(problem, problem.execution_time)
    shortfall = _first_gap_shortfall(problem, times)
    delays = (_round_up(shortfall * factor, settings.servo_period) for factor in START_DELAYS)
    return _retimed_in_parts(problem, settings, options, failed, (
        (_round_up(problem.execution_time + delay, settings.servo_period),
         np.concatenate([times[:1], times[1:] + delay]),
         f'every via point {delay * 1e3:.0f} ms later: the first is further from the moving '
         f'start than its nominal time allows') for delay in delays))


#: Factors a path planned in parts is stretched by, in turn, its nominal times with it,
#: where it is infeasible at its own T, before the whole path's minimum time is solved: a
#: first part that cannot take a reversing start's motion in its nominal time mostly can
#: with 10 % more, where the minimum time of a 100-pose path (101 intervals, IPOPT from
#: each of its starts, then SLSQP) had taken 14 s.
PART_STRETCHES = (1.1, 1.25, 1.5, 2.0)


def _stretched_in_parts(problem, settings, options, times, failed):
    """
    Return the first feasible plan in parts at T stretched by :data:`PART_STRETCHES`.

    Otherwise ``failed`` itself, the plan at the request's own T (also for a path planned
    whole), as :func:`_retimed_in_parts` returns it.
    """
    if not _in_parts(problem, settings):
        return failed
    durations = (_round_up(problem.execution_time * factor, settings.servo_period)
                 for factor in PART_STRETCHES)
    return _retimed_in_parts(problem, settings, options, failed, (
        (duration, None if times is None else times * (duration / problem.execution_time),
         f'the nominal times stretched by {duration / problem.execution_time:.3g}, planned '
         f'in parts') for duration in durations))


def _retimed_in_parts(problem, settings, options, failed, retimings):
    """
    Return the first feasible plan in parts at each (T, nominal times, why) of ``retimings``.

    Its message says that T was extended, and why. Otherwise ``failed`` itself; the
    iterations of every retiming tried are added to either.
    """
    iterations = failed.iterations
    options = replace(options, diagnose_infeasible=False)
    for duration, times, why in retimings:
        anchoring = problem.anchoring
        if anchoring is not None:
            anchoring = replace(anchoring, nominal_times=times)
        result = _solve(replace(problem, execution_time=duration, anchoring=anchoring),
                        settings, options, times)
        iterations += result.iterations
        if result.feasible:
            return replace(result, iterations=iterations, message=(
                f'extended T from {problem.execution_time:g} s to {duration:g} s ({why}): '
                f'{result.message}'))
        if options.should_stop:
            break
    return replace(failed, iterations=iterations)


def _fastest(problem, options):
    """Return the minimum-time plan of a fixed-time problem's via points."""
    return plan(replace(problem, mode=Mode.MIN_TIME, execution_time=None), options=options)


def _extended(problem, settings, options, fastest):
    """
    Plan at the requested T or the minimum feasible one, whichever is longer.

    That T is rounded up to the servo period (and raised by 1 % steps while the limits do
    not hold there); the minimum-time intervals start the fixed-time solve. At the minimum
    T itself (on the servo grid, where those intervals meet every limit) only the first
    solver of the policy polishes them (:func:`_polished`): where it fails, IPOPT would
    take some 30 ms to lower the jerk integral by about 1 % (median of the recorded node
    requests).
    """
    duration = problem.execution_time
    minimum = fastest.execution_time
    extended = max(_round_up(minimum, settings.servo_period), duration)
    iterations = fastest.iterations
    if math.isclose(extended, minimum, rel_tol=0, abs_tol=1e-12):
        retry = _polished(replace(problem, execution_time=extended), options, fastest)
        iterations += retry.iterations
    else:
        while True:
            retry = plan(replace(problem, execution_time=extended),
                         initial_intervals=fastest.spline.intervals, options=options)
            iterations += retry.iterations
            if retry.feasible or extended > 4 * minimum or options.should_stop:
                break
            extended = _round_up(extended * 1.01, settings.servo_period)
    if extended == duration:
        return replace(retry, min_feasible_time=minimum, iterations=iterations)
    return replace(retry, message=f'extended T from {duration:g} s to {extended:g} s '
                                  f'(minimum feasible): {retry.message}',
                   min_feasible_time=minimum, iterations=iterations)


#: Iteration cap of the jerk optimum at the minimum T (:func:`_polished`).
POLISH_ITERATIONS = 8
#: The least relative decrease of the jerk integral for which an unconverged polish is the
#: plan: a smaller one is not worth a plan that is not the optimum of anything.
POLISH_GAIN = 1e-3


def _polished(problem, options, fastest):
    """
    Return the minimum-time intervals at their own T, their jerk integral lowered.

    The first solver of the policy runs from them within :data:`POLISH_ITERATIONS`. Its
    answer is the plan where it meets every limit and converged, or lowered the jerk
    integral by :data:`POLISH_GAIN` at least (the plan then says that it is not the
    optimum); otherwise the minimum-time intervals are. At the minimum T there is little
    room, and the SQP mostly ends at its cap still lowering the jerk integral. Against a
    cap of 15 with only converged answers kept, on 800 4-pose requests of the latency
    rows' kind (three chains of 200 1-3 deg rolls each taking over 12-30 ms into the
    previous plan, one 0.1-0.25 s into it): the requests' solver iterations 8-15 %
    fewer (26,778 rather than 29,789), the same T on all, the jerk integral lower on 75
    (by up to 6.8 %) and higher on 30 (by up to 2.0 %, where 9-15 iterations had
    converged), 0.04-0.11 % lower in geometric mean per chain; 108 of the 800 plans are
    not converged. With unconverged answers kept at a cap of 15, no integral higher and
    0.11-0.22 % lower in geometric mean, but the same iterations.
    """
    retry = plan(problem, initial_intervals=fastest.spline.intervals,
                 options=replace(options, fall_back=False, diagnose_infeasible=False,
                                 max_iterations=POLISH_ITERATIONS))
    lowered = retry.objective < (1 - POLISH_GAIN) * fastest.objective
    if retry.feasible and (retry.converged or lowered):
        return retry
    kept = evaluate(problem, fastest.spline.intervals)
    v, a, j = kept.peak_ratios
    return replace(kept, solver=fastest.solver, converged=fastest.converged,
                   iterations=retry.iterations,
                   message=f'fixed_time T={problem.execution_time:g} s at the minimum-time '
                           f'intervals ({retry.solver} did not lower their jerk integral), '
                           f'peak ratios v {v:.3f}, a {a:.3f}, j {j:.3f}')


def check_strokes(result: Plan, settings) -> Plan:
    """Reject a feasible plan whose samples leave the platform's stroke range."""
    geometry = settings.platform
    if not result.feasible or geometry is None:
        return result
    positions = result.samples.positions
    outside = outside_stroke_range(geometry, positions)
    if outside is None:
        return result
    index, leg, name, bound = outside
    return replace(result, status=PlanStatus.INFEASIBLE,
                   message=f'sample {index}: {settings.joint_names[leg]} stroke '
                           f'{positions[index, leg]:.6g} m is beyond {name} {bound:g} m')

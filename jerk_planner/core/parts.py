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
Planning a long path in parts (the paper's M-part scheme, Eq. 11-12).

The path's via points are cut into parts of at most ``part_size`` gaps that share their
end points; each part is a small jerk-optimal problem of its own, solved in turn, and the
parts join with equal position, velocity and acceleration, so the whole trajectory stays
C2. Each part keeps its nominal duration, so the path keeps its timing at every junction.

A part whose limits cannot hold in its nominal time absorbs the next part, and so on
until it can; at the end of the path, it absorbs the parts before it instead; a part that
still cannot at :data:`MAX_PART_GAPS` gaps makes the path infeasible. Only the junctions
inside a merged part lose their timing. From a moving start (a replan taking
over a running plan) the first part spans at least two parts' gaps
(:data:`MOVING_START_PARTS`) and 0.2 s (:data:`MOVING_START_TIME`): a first part of one
part's gaps mostly cannot take the start's motion in its nominal time, and IPOPT took
100-200 iterations to find it infeasible; the longer span gives the start's motion room
(a lower jerk integral) and IPOPT fewer iterations. Where IPOPT finds that longer first
part infeasible, the first part of two parts' gaps is tried before merging goes on. From
any start the first part also has room for its first gap (:data:`FIRST_GAP_ROOM`): a
replan's path can start millimetres from the takeover state.

The junction velocity and acceleration are the paper's Eq. 11-12 boundary conditions. As
printed those are inconsistent (the middle line of Eq. 11 assigns v_n^1 for every part,
and Eq. 12 divides a velocity change by the whole T): here they are the velocity and
acceleration, at the junction's nominal time, of the clamped cubic spline through all via
points at their nominal times (with the path's own end velocities), capped at 99 % of each
limit. That is an estimate, so the result is a feasible but not the jointly optimal plan;
its objective gap to the whole-path optimum is measured in the tests.

Each part starts at its via points' nominal times (the virtual knots halving its first and
last gaps). The junction states come from the clamped spline through those times, so the
start is that spline's own piece of the part, and between smooth via points already the
part's optimum to a negligible jerk integral (:data:`.planner.NEGLIGIBLE_JERK`), and no
solve runs: on 10 of the planner node's 100-pose roll requests, 213 of 250 parts at the
20 ms cycle (where the proportional shape of paper Eq. 20 starts 1e5-1e6 x above the
optimum) and 204 of 254 at T = 4 s, each of which IPOPT took 10-30 ms to lower by
round-off. Such a part is not sampled on its own (:func:`.planner.unsampled_start_plan`):
the joined plan is.

Parts go to IPOPT in full space, not to the dense SQP that plans other problems of their
size: on the planner node's 100-pose requests at the 20 ms cycle (10 in process) the dense
SQP first made a request 3.5x slower (p50 657 against 186 ms); where it is not at the
optimum already, the start lies in a flat valley of the jerk integral along which the SQP
crawls.
"""

import dataclasses
from dataclasses import replace
import time

import numpy as np
from scipy.interpolate import CubicSpline

from .constraints import exact_peaks
from .planner import (nominal_intervals, Plan, plan, PlanStatus, proportional_intervals,
                      unsampled_start_plan)
from .problem import Boundary, Mode, Problem, ProblemError
from .sampling import sample, sampled_peaks, within_limits
from .solvers.policy import for_parts
from .solvers.sqp import SolverOptions
from .spline import KnotSpline


def nominal_times(problem: Problem, duration: float) -> np.ndarray:
    """Share T out over the via points as in paper Eq. 20: their times, shape (m,)."""
    shares = proportional_intervals(problem, duration)
    gaps = np.concatenate([[shares[0] + shares[1]], shares[2:-2], [shares[-2] + shares[-1]]])
    if problem.waypoints.shape[0] == 2:
        gaps = np.array([duration])
    return np.concatenate([[0.0], np.cumsum(gaps)])


def part_bounds(point_count: int, part_size: int):
    """(first, last) via-point index of every part; consecutive parts share a point."""
    ends = list(range(0, point_count - 1, part_size)) + [point_count - 1]
    return list(zip(ends[:-1], ends[1:]))


def _junction_states(problem, times):
    """Velocity and acceleration at every via point from the clamped spline, capped."""
    boundary = problem.boundary
    spline = CubicSpline(times, problem.waypoints,
                         bc_type=((1, boundary.start_velocity), (1, boundary.end_velocity)))
    cap = 0.99
    velocity = np.clip(spline(times, 1), -cap * problem.limits.velocity,
                       cap * problem.limits.velocity)
    acceleration = np.clip(spline(times, 2), -cap * problem.limits.acceleration,
                           cap * problem.limits.acceleration)
    velocity[0], acceleration[0] = boundary.start_velocity, boundary.start_acceleration
    velocity[-1], acceleration[-1] = boundary.end_velocity, boundary.end_acceleration
    return velocity, acceleration


#: How many parts' gaps the first part spans at least from a moving start. On 20 of the
#: planner node's 100-pose roll requests in process, each taking over 30 ms into the
#: previous plan at the 20 ms cycle, the first part of 4 gaps was infeasible in 12: IPOPT's
#: iterations 864 rather than 2712 with 2 (p50 48 rather than 123 ms, max 88 rather than
#: 324), 1881 rather than 4792 taking over at 0.12 s (19 of 20 infeasible); at T = 4 s,
#: where all 20 were feasible, 2632 rather than 2577 (p50 83 rather than 64 ms).
MOVING_START_PARTS = 2
#: From a moving start the first part also reaches at least this far, s of nominal time:
#: at the 20 ms cycle 3 parts' gaps (0.24 s), at T = 4 s for 100 poses still 2 (0.32 s).
#: On 40 consecutive 100-pose roll requests at the 20 ms cycle, each taking over 0.05,
#: 0.08, 0.12 or 0.15 s into the previous plan, in process (against 2 parts' gaps alone):
#: solver iterations in all 1598, 1806, 2200, 2679 rather than 1703, 2367, 3904, 4263
#: (solve time 1.9, 2.0, 2.5, 2.9 s rather than 1.6, 2.4, 3.8, 4.2 s); the median jerk
#: integral 9.5, 18.0, 42.9, 40.5 rather than 60.7, 139.8, 81.6, 68.7 m^2/s^5, as the
#: start's motion plays out over more gaps; the slowest request 138, 156, 279, 212 rather
#: than 157, 573, 273, 266 ms. 0.25 and 0.3 s (4 parts) took more iterations than 0.2.
MOVING_START_TIME = 0.2
#: A part absorbs the next (or, at the path's end, the previous) parts only while it spans
#: at most this many gaps. On 600 of the planner node's 100-pose requests at the 20 ms
#: cycle taking over 0-40 ms after the previous plan's answer, no part of more than 20 gaps
#: was feasible where a smaller one was not; one request, whose first part could not take
#: the start's reversal in its nominal time, had merged on to the whole path (100 gaps) and
#: spent 24 s in IPOPT at its cap before its extension.
MAX_PART_GAPS = 20


#: The first part also spans at least this many times its first gap's shortest time
#: (:func:`shortest_first_gap_time`) of nominal time, within :data:`MAX_PART_GAPS`: a
#: replan's path can start millimetres from the takeover state, due one instruction cycle
#: later, and the first part was then merged one part at a time, IPOPT finding each
#: infeasible at 70-150 ms. On 60 100-pose roll requests taking over 0.3-1.5 s into the
#: previous plan (20 ms cycle, in process): 10.7 s in all rather than 11.9, p99 288 rather
#: than 476 ms, the sum of the jerk integrals 1064 rather than 13091 m^2/s^5 (with 1.5 x,
#: 20687; 2 x, 1792; 3 x, 1003), p50 171 rather than 141 ms (longer first parts to
#: solve); taking over 12-30 ms in, one of 60 requests changed (the jerk integrals' sum 352
#: rather than 408); of 16 taking over 0.1 s into a 4-pose plan, 1.0-2.5 x lower jerk
#: integrals on 9. A longer first part IPOPT finds infeasible gives way to the usual span.
FIRST_GAP_ROOM = 2.5


def shortest_first_gap_time(problem: Problem) -> float:
    """
    Return the shortest time (s) of the first gap at the limits alone, from rest to rest.

    Each joint's over its distance d: d / V, 2 sqrt(d / A) and (32 d / J)^(1/3), whichever
    is longest (bang-bang velocity, acceleration and jerk profiles); the slowest joint's.
    The start's own motion is left aside.
    """
    distance = np.abs(problem.waypoints[1] - problem.waypoints[0])
    limits = problem.limits
    return float(np.max(np.maximum.reduce([distance / limits.velocity,
                                           2 * np.sqrt(distance / limits.acceleration),
                                           np.cbrt(32 * distance / limits.jerk)])))


def _first_gap_span(problem, times, junctions) -> int:
    """Parts' gaps of a first part with room for its first gap (:data:`FIRST_GAP_ROOM`)."""
    span = _span_reaching(times, junctions, FIRST_GAP_ROOM * shortest_first_gap_time(problem))
    while span > 1 and junctions[span] - junctions[0] > MAX_PART_GAPS:
        span -= 1
    return span


def _moving_start_span(times, junctions) -> int:
    """Parts' gaps of the first part from a moving start (:data:`MOVING_START_TIME`)."""
    return min(max(_span_reaching(times, junctions, MOVING_START_TIME), MOVING_START_PARTS),
               len(junctions) - 1)


def _span_reaching(times, junctions, duration) -> int:
    """
    Parts' gaps of the first part whose nominal time reaches ``duration`` (s), all at most.

    ``times`` are the via points' nominal times (s), ``junctions`` the via-point index of
    every part's start and of the path's end.
    """
    reached = np.flatnonzero(times[junctions] >= duration)
    return int(reached[0]) if reached.size else len(junctions) - 1


def plan_in_parts(problem: Problem, part_size: int, times=None,
                  options: SolverOptions = SolverOptions()) -> Plan:
    """
    Plan a fixed-time path part by part (paper Eq. 11-12, see the module notes).

    Parameters
    ----------
    problem : Problem
        A ``fixed_time`` problem.
    part_size : int
        Gaps per part, >= 1; a path with no more gaps is planned whole.
    times : ndarray, shape (m,), optional
        Nominal via-point times in s from 0 to T; by default the problem's anchoring
        times, else T shared out as in Eq. 20. With anchoring, each part is anchored too.
    options : SolverOptions
        Passed to each part's solve.

    Returns
    -------
    Plan
        ``OK`` when every part is feasible; otherwise the status of the part that stayed
        infeasible up to the end of the path, with its message naming its via points.

    """
    if problem.mode is not Mode.FIXED_TIME:
        raise ProblemError('part_size: planning in parts needs mode fixed_time')
    if part_size < 1:
        raise ProblemError(f'part_size: must be >= 1, got {part_size}')
    started = time.perf_counter()
    duration = float(problem.execution_time)
    anchoring = problem.anchoring
    if anchoring is not None:
        times = anchoring.nominal_times
    elif times is None:
        times = nominal_times(problem, duration)
    times = np.asarray(times, dtype=float)
    velocity, acceleration = _junction_states(problem, times)
    junctions = [first for first, _ in part_bounds(problem.waypoints.shape[0], part_size)]
    junctions.append(problem.waypoints.shape[0] - 1)
    end = len(junctions) - 1

    part_options = for_parts(options)

    def solve(first_index, last_index):
        first, last = junctions[first_index], junctions[last_index]
        boundary = Boundary(velocity[first], acceleration[first], velocity[last],
                            acceleration[last])
        part_anchoring = None if anchoring is None else replace(
            anchoring, nominal_times=times[first:last + 1] - times[first],
            tolerance=anchoring.tolerances[first:last + 1])
        part = dataclasses.replace(problem, waypoints=problem.waypoints[first:last + 1],
                                   boundary=boundary,
                                   execution_time=float(times[last] - times[first]),
                                   anchoring=part_anchoring)
        start = nominal_intervals(times[first:last + 1])
        unsolved = unsampled_start_plan(part, start)
        if unsolved is not None:
            return unsolved
        return plan(part, initial_intervals=start, options=part_options)

    parts = []
    starts = []
    first_index = 0
    usual = 1 if problem.boundary.starts_at_rest else _moving_start_span(times, junctions)
    first_span = max(usual, _first_gap_span(problem, times, junctions))
    while first_index < end:
        last_index = min(first_index + (first_span if first_index == 0 else 1), end)
        result = solve(first_index, last_index)
        if not result.feasible and first_index == 0 and first_span > usual:
            last_index = usual
            result = solve(0, last_index)
        if not result.feasible and first_index == 0 and usual > MOVING_START_PARTS:
            # IPOPT can find the longer first part locally infeasible where the shorter one
            # is solved: merged on, one such request grew to 34 intervals and took 1.9 s.
            shorter = solve(0, MOVING_START_PARTS)
            if shorter.feasible:
                result, last_index = shorter, MOVING_START_PARTS
        while (not result.feasible and last_index < end
               and junctions[last_index + 1] - junctions[first_index] <= MAX_PART_GAPS):
            last_index += 1
            result = solve(first_index, last_index)
        while (not result.feasible and last_index == end and parts
               and junctions[end] - junctions[starts[-1]] <= MAX_PART_GAPS):
            parts.pop()
            first_index = starts.pop()
            result = solve(first_index, end)
        if not result.feasible:
            return dataclasses.replace(
                result, problem=problem, solve_time_s=time.perf_counter() - started,
                message=f'via points {junctions[first_index]}-{junctions[last_index]}: '
                        f'{result.message}')
        parts.append(result)
        starts.append(first_index)
        first_index = last_index
    return join_plans(problem, parts, started)


def join_plans(problem: Problem, parts, started: float, provenance=None) -> Plan:
    """
    Join consecutive plans that share their junction knots into one verified plan.

    ``started`` is the ``time.perf_counter()`` reading when planning began. The plan names
    the solvers of its parts and has converged when all have, unless ``provenance`` (a
    plan) gives its ``solver``, ``converged`` and message suffix instead.
    """
    offsets = np.cumsum([0] + [p.spline.times.size - 1 for p in parts[:-1]])
    spline = KnotSpline(np.concatenate([p.intervals for p in parts]),
                        np.vstack([parts[0].spline.positions[:1]]
                                  + [p.spline.positions[1:] for p in parts]),
                        np.vstack([parts[0].spline.accelerations[:1]]
                                  + [p.spline.accelerations[1:] for p in parts]))
    virtual = tuple(int(o + k) for o, p in zip(offsets, parts) for k in p.virtual_knots)
    samples = sample(spline, problem.servo_period)
    peaks = sampled_peaks(samples, problem.limits)
    worst = exact_peaks(spline, problem.limits).ratios.max(axis=1)
    status, message = PlanStatus.OK, (
        f'fixed_time T={spline.duration:g} s in {len(parts)} parts, peak ratios '
        f'v {worst[0]:.3f}, a {worst[1]:.3f}, j {worst[2]:.3f}')
    solver = '+'.join(dict.fromkeys(p.solver for p in parts))
    unconverged = sum(not p.converged for p in parts)
    if provenance is not None:
        solver, unconverged = provenance.solver, int(not provenance.converged)
    if unconverged:
        message += (f'; not the optimum: {solver} stopped unconverged in {unconverged} of '
                    f'{len(parts)} parts')
    if not within_limits(peaks):
        status, message = PlanStatus.NOT_CONVERGED, f'verification failed: {message}'
    return Plan(problem, status, spline, sum(p.objective for p in parts), peaks, samples,
                sum(p.iterations for p in parts), time.perf_counter() - started, message,
                virtual_knots=virtual, solver=solver, converged=not unconverged)

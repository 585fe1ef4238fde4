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
Which solver plans which problem, and what runs when it fails: the policy in one place.

With ``SolverOptions.formulation`` ``'auto'`` (the default) and casadi installed:

================================================  =============================================
problem                                           solvers, in the order they are tried
================================================  =============================================
fixed_time, up to :data:`DENSE_MAX_INTERVALS`      dense_sqp (then scaled), full_space,
                                                  reduced, start
fixed_time, more intervals                        full_space, reduced, start
fixed_time, a part of a long path (paper Eq. 11)  full_space, start (:func:`for_parts`;
                                                  a part that fails is merged)
min_time, up to :data:`DENSE_MAX_INTERVALS`        dense_sqp from :data:`MIN_TIME_DENSE_STARTS`
                                                  (dense_sqp scaled, then full_space
                                                  stretched, :data:`FAST_BASIN_STRETCH`,
                                                  from an earlier start's iterate where the
                                                  answer is :data:`SLOWER_BASIN` longer);
                                                  failing that, dense_sqp scaled, then
                                                  full_space, from their shortest nearly
                                                  feasible iterate (:data:`ITERATE_DRIFT`),
                                                  then as below
min_time                                          full_space from each of
                                                  :data:`MIN_TIME_STARTS` (at most
                                                  :data:`MIN_TIME_MAX_ITERATIONS` each),
                                                  some again uncapped, then reduced
time_jerk                                         full_space, reduced
anchored timing, or finite differences            reduced
================================================  =============================================

``'dense_sqp'`` starts every fixed-time and minimum-time solve with the dense SQP whatever
its size,
``'full_space'`` skips it, ``'reduced'`` (and a machine without casadi) uses SLSQP alone.
``start`` is the start intervals, when a solver's answer is unusable; ``reduced`` at a free T
is the minimax over the shape at rest and SLSQP with restarts otherwise (:mod:`.planner`).
Every plan names the solver that produced it (:attr:`.planner.Plan.solver`) and whether it
converged. For a request of the node, :func:`minimum_time_first` says when an
``extend_time`` request solves its minimum time before its own T.
"""
from __future__ import annotations

from dataclasses import replace

from . import full_space
from .dense_sqp import DENSE_MAX_INTERVALS
from .sqp import SolverOptions
from ..problem import Problem

#: The dense SQP's minimum-time starts, until one gives a minimum time: the proportional
#: shape (paper Eq. 20) at half its time-scaling minimum T with its first, virtual,
#: interval at 3 % of its share, then that shape as it is. A minimum time from a moving
#: start has two kinds of local minima: one that reverses at once, in a first interval of a
#: few milliseconds, and one that lets the start's acceleration play out over a first real
#: gap of more than half of T, up to 2.5 x longer. On the 200 recorded node requests
#: (test/data/node_requests): 189 at the multi-start reference's T rather than 184 from
#: the half shape alone (and from IPOPT's own starts), 195 answered by the dense SQP rather
#: than 190, p50 4.6 ms rather than 2.9 (14 iterations rather than 8); on 200 4-pose
#: requests taking over 30 ms into the previous plan, IPOPT's iterations 4768 rather than
#: 7226 (p90 56 ms rather than 93, in process). The scaled shape itself answers 189 but 182
#: at the reference, and the half shape followed by the short first interval 183.
MIN_TIME_DENSE_STARTS = ('half_short_first', 'half')
#: Iteration caps of the dense SQP's minimum time from one start: where the first run ends
#: unconverged and its last iterate, moved onto its active rows, is no KKT point
#: (:mod:`.vertex`), the SQP runs again from that iterate, its line search's merit penalty
#: reset. Against one run of 40, with :data:`SLOWER_BASIN_RATIO` 2.5: on the 200 recorded
#: node requests, 197 at the multi-start reference rather than 196, 12 to IPOPT rather
#: than 13, 4897 solver iterations in all rather than 5103; on 200 4-pose requests taking
#: over 30 ms into the previous plan, 37 to IPOPT rather than 41, 13076 iterations rather
#: than 15946, the same 198 at the reference; at a fixed T of 1.02 x the minimum on the
#: recorded ones, 5932 rather than 6458, the same 198 at the reference's objective. Other
#: splits, by iterations in all on both minimum-time sets (with the ratio at 2.0; 21049
#: for one run of 40): 25 + 25 18711, 30 + 10 19546, 30 + 20 20173, 22 + 18 18370, 25 +
#: 15 17950.
MIN_TIME_DENSE_ITERATIONS = (25, 15)
#: A dense answer longer than this many times an earlier start's last iterate, which meets
#: every limit to :data:`SLOWER_BASIN_RATIO`, is likely the slower kind of minimum: the
#: dense SQP scaled by that iterate, or where it fails IPOPT, then runs from there
#: (:func:`.planner.plan`). Measured with IPOPT alone: on the recorded requests it ran 11
#: times and 196 are at the reference rather than 189; on 200 4-pose requests taking over
#: 30 ms into the previous plan, 11 times, IPOPT's iterations 4371 rather than 4768.
SLOWER_BASIN = 1.3
#: With the caps of :data:`MIN_TIME_DENSE_ITERATIONS`, recorded request 68's short first
#: interval ends at 2.15 x a limit, 0.25 s, where IPOPT finds 0.196 s and the half shape
#: converges at 0.474 s: at 2.0 the request had 0.474 s, and its fixed T at 1.02 x the
#: reference 3.8 x the reference's jerk integral.
SLOWER_BASIN_RATIO = 2.5
#: Where the SQP scaled by such an iterate does not find the faster minimum either, IPOPT
#: starts from the iterate with all but its first, virtual, interval this many times
#: longer: the start's motion plays out in the first as at the iterate, and the rest has
#: the time that the iterate, a little beyond a limit, lacked. On 7 chains of 200 4-pose
#: requests of the latency rows' kind (1-3 deg rolls, each taking over 12-30 ms into the
#: previous plan), IPOPT from the iterate itself found the faster minimum on 3 of the 8
#: requests where it ran, from this stretch on 7 (T 0.17-0.22 s against 0.32-0.40 s from
#: the SQP), the same IPOPT iterations in all (1325 on those chains and the recorded and
#: early-takeover sets). 1.15, 1.5 and 2 each missed another of the 8; 1.3 then 1.5 where
#: 1.3 fails found the eighth too, at twice the IPOPT time where neither does (150 ms).
FAST_BASIN_STRETCH = 1.3
#: Where no dense start gives a minimum time, and the dense SQP scaled by it fails too,
#: IPOPT's first start is the shortest of their last iterates that meet every limit to
#: :data:`SLOWER_BASIN_RATIO` (the numbers below: IPOPT without the scaled run): the SQP
#: mostly ended
#: crawling along its active rows at the optimum's T, a little beyond a limit. Its answer
#: is kept unless it is over this many times as long as that iterate (IPOPT then left for
#: another local minimum: 1.33 x the reference on one request); IPOPT's own starts follow.
#: On 200 4-pose requests taking over 30 ms into the previous plan (41 where the SQP
#: failed): IPOPT's iterations 4188 rather than 6225, p99 127 rather than 145 ms, the same
#: 198 at the reference; on the 200 recorded requests, p99 56 rather than 76-90 ms, the
#: same 196. The iterate with the fewest limit excess instead, 2.2 x the minimum on
#: recorded request 44 (the other kind of minimum).
ITERATE_DRIFT = 1.05
#: Starts of IPOPT's minimum time, in order, until one is verified: the proportional shape
#: (paper Eq. 20) scaled in time, a start that meets every limit (it converged in 4 of the
#: 6 node requests where the scaled shape had not), uniform intervals (one recorded node
#: request where both failed and SLSQP had stayed 37x above the minimum), and the scaled
#: shape at half its T (a request starting at 0.96 x the acceleration limit, where the
#: others failed and no feasible start exists for SLSQP: the request had been refused) and
#: at a quarter of it.
MIN_TIME_STARTS = ('scaled', 'feasible', 'uniform', 'half', 'quarter')
#: The starts tried once more without the cap where every capped one failed. Where these
#: failed too, SLSQP from a feasible start had ended 7-32x above the minimum with no limit
#: active (1.96 s and 10.7 s for 4-pose requests whose minimum is 0.275 and 0.336 s,
#: test/data/refused_requests), and the plan then left the stroke range and was refused.
MIN_TIME_UNCAPPED_STARTS = ('scaled', 'half', 'quarter')
#: IPOPT's iteration cap for each minimum-time start of a problem of up to
#: :data:`DENSE_MAX_INTERVALS` intervals, some starts then running once more without it
#: (:data:`MIN_TIME_UNCAPPED_STARTS`): a start that has not converged by then rarely does,
#: and the next one is cheaper. On the 200 recorded node requests (test/data/node_requests),
#: against one cap of 200: 184 rather than 183 at the multi-start reference's T, p99 207
#: rather than 366 ms in one pair of runs (the same iterations in every run).
MIN_TIME_MAX_ITERATIONS = 100
#: Up to this many intervals, an ``extend_time`` request that may be infeasible solves its
#: minimum time first: for a 4-pose request that costs about one fixed-time solve (26 ms
#: median), against 30-300 ms for IPOPT to prove its T infeasible; on a long path the
#: minimum time costs far more than the fixed-time solve it might save.
MIN_TIME_FIRST_MAX_INTERVALS = 12


def solvers(problem: Problem, options: SolverOptions, phase: str = 'fixed_time'
            ) -> tuple[str, ...]:
    """
    Return the formulations tried for ``problem``, in order (the table above).

    ``phase``: ``'fixed_time'``, ``'min_time'`` or ``'time_jerk'``; a min_time plan's
    solves at a T on the servo grid are fixed-time phases.
    """
    anchored = problem.anchoring is not None and not problem.anchoring.is_free
    if (options.finite_differences or anchored or options.formulation == 'reduced'
            or not full_space.available()):
        return ('reduced',)
    dense = phase != 'time_jerk' and (options.formulation == 'dense_sqp' or (
        options.formulation == 'auto' and problem.interval_count <= DENSE_MAX_INTERVALS))
    return ('dense_sqp',) * dense + ('full_space', 'reduced')


def for_parts(options: SolverOptions) -> SolverOptions:
    """
    Return the options of one part of a long path.

    IPOPT in full space where ``'auto'`` would pick the dense SQP, no infeasibility
    diagnosis, and no fallback: a part IPOPT does not solve (locally infeasible, or at its
    iteration cap) is merged with the next one instead. On the paper's roll in parts of 4
    (46 parts, from their nominal times) SLSQP's check of IPOPT's infeasible verdict
    changed no part; on the planner node's 100-pose requests at the 20 ms cycle (20 in
    process), where the first part from a reversing start often is infeasible, it had cost
    100-200 ms there: p50 125 rather than 193 ms, p90 177 rather than 414, the same jerk
    integrals. SLSQP after IPOPT's iteration cap took 1.0 s on one such request taking
    over 80 ms into the previous plan (1.3 s in all), and failed too.
    """
    options = replace(options, diagnose_infeasible=False, fall_back=False)
    if options.formulation == 'auto' and full_space.available():
        options = replace(options, formulation='full_space')
    return options


def minimum_time_first(problem: Problem, scaled_time: float) -> bool:
    """Whether a fixed-time ``extend_time`` request solves its minimum time first."""
    return (problem.interval_count <= MIN_TIME_FIRST_MAX_INTERVALS
            and problem.execution_time < scaled_time)


def minimum_time_iterations(problem: Problem) -> int | None:
    """Return the iteration cap of one minimum-time start (None: the options' own)."""
    return MIN_TIME_MAX_ITERATIONS if problem.interval_count <= DENSE_MAX_INTERVALS else None

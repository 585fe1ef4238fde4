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
A minimum time's last SQP iterate moved onto its active limit rows, and its stationarity.

A minimum time (paper Eq. 13 with T free) is a vertex: as many active limit rows (Eq.
16-19, :func:`.constraints.limit_ratios`) and interval bounds as intervals. Where the
optimum is not unique (two virtual intervals that trade time with no limit active between
them) and two legs' jerk rows are nearly parallel, the dense SQP crawls near the vertex
without converging, its iterate a little beyond a jerk limit. :func:`onto_active_rows`
moves it onto the rows within :data:`ACTIVE_BAND` of their limit by least-norm Gauss-Newton
steps, and :func:`stationarity` says how far the point is from a KKT point of the minimum
time, the multipliers found by non-negative least squares (scipy's ``nnls``, an active-set
method: 7 us on a 7 x 9 system, where the interior-point ``lsq_linear`` took 2.4 ms, and the
same intervals on all 400 recorded and early-takeover node requests). A KKT point still a
little beyond a limit is stretched in time (:func:`stretched_within_limits`), or moved
along the segment to a point that meets every limit until one is active
(:func:`towards_within_limits`). A minimum time lengthened onto the servo grid is moved
within the limits at its new T (:func:`within_limits_at_time`), its extra time shared anew
about a virtual knot where no stretch holds (:func:`split_at_virtual_knot`).
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import minimize_scalar, nnls

from .sqp import IntervalModel

#: Rows within this much of their limit (ratio) are moved onto it.
ACTIVE_BAND = 1e-3
#: Singular values of the active rows' Jacobian below this share of the largest are
#: dropped from a step: the flat directions (two virtual intervals trading time), along
#: which a least-norm step with every direction kept ran to seconds. On 200 4-pose node
#: requests taking over 30 ms into the previous plan, from the half shape alone, 144
#: minimum times answered by the dense SQP and this repair rather than 123 (1e-10), none
#: further than 0.1 % above IPOPT's.
SINGULAR_CUTOFF = 1e-4
#: Gauss-Newton steps at most, and the halvings of each.
STEPS = 4
HALVINGS = 5
#: Rows within this much of their limit count as active in :func:`stationarity`.
STATIONARITY_BAND = 1e-4
#: The moved point's worst ratio is at least 1 - ON_LIMIT x margin.
ON_LIMIT = 2
#: Steps of :func:`within_limits_at_time`.
AT_TIME_STEPS = 10
#: :func:`stretched_within_limits` takes a point at most this far beyond a limit (ratio).
STRETCH_BAND = 1e-3
#: Shares of the extra time tried for the first of two intervals about a virtual knot
#: (:func:`split_at_virtual_knot`): their bounds, how many, and the tolerance of the best.
SPLIT_BOUNDS = (0.02, 0.98)
SPLIT_SCAN = 25
SPLIT_TOLERANCE = 1e-4
#: Stretches by the worst ratio of :func:`stretched_within_limits`, at most, and the
#: bisections of the least one (the band down to the margin: 1e-3 to 2e-7 in 13).
STRETCHES = 3
BISECTIONS = 16


def onto_active_rows(model: IntervalModel, intervals, margin: float) -> np.ndarray:
    """
    Return ``intervals`` (s) moved onto their near-active limit rows, aimed at 1 - margin.

    Each step is the least-norm solution of the linearised rows, truncated at
    :data:`SINGULAR_CUTOFF`, so that it does not move along the directions in which T is
    flat, halved (at most :data:`HALVINGS` times) until the worst ratio decreases, or,
    once every limit holds, until it rises and every limit still holds; stops at most
    :data:`ON_LIMIT` x ``margin`` inside the worst limit (a minimum time has a limit
    active), or where no step helps. A step that ended every limit's excess had left
    recorded node request 177 3.1e-6 inside its jerk limit on one CPU.
    """
    problem = model.problem
    h = np.maximum(np.asarray(intervals, dtype=float), problem.min_interval)
    ratios = model.limit_ratios(h)
    for _ in range(STEPS):
        current = np.abs(ratios).max()
        if 1 - ON_LIMIT * margin <= current <= 1.0:
            break
        moved = _halved(model, h, _least_norm_step(model, h, ratios, 1 - margin),
                        lambda worst: worst < current if current > 1.0
                        else current < worst <= 1.0)
        if moved is None:
            break
        h, ratios = moved
    return h


def within_limits_at_time(model: IntervalModel, intervals, margin: float):
    """
    Return intervals (s) of the same T as ``intervals`` that meet every limit, or None.

    As :func:`onto_active_rows`, but each step keeps T: it is the least-norm solution of
    the linearised near-active rows (aimed at 1 - 10 x margin) among the steps whose
    intervals sum to 0. For minimum-time intervals stretched onto the servo grid (a few
    tenths of a millisecond longer, a limit a little beyond), where a jerk optimum at that
    T was solved otherwise.
    """
    problem = model.problem
    h = np.maximum(np.asarray(intervals, dtype=float), problem.min_interval)
    duration = h.sum()
    # An orthonormal basis of the steps that keep T.
    keep_time = np.linalg.svd(np.ones((1, h.size)))[2][1:].T
    ratios = model.limit_ratios(h)
    for _ in range(AT_TIME_STEPS):
        current = np.abs(ratios).max()
        if current <= 1.0:
            return h
        step = _least_norm_step(model, h, ratios, 1 - 10 * margin, keep_time)
        moved = _halved(model, h, step, lambda worst: worst < current, duration)
        if moved is None:
            return None
        h, ratios = moved
    return h if np.abs(ratios).max() <= 1.0 else None


def split_at_virtual_knot(model: IntervalModel, intervals, duration: float, first: int):
    """
    Return ``intervals`` (s) lengthened to ``duration``, the two about a virtual knot split anew.

    The intervals ``first`` and ``first + 1`` meet at the virtual knot next to the start or
    the end (paper Eq. 5); they take the extra time, shared between them so that the worst
    limit ratio of ``model`` is least: a scan of :data:`SPLIT_SCAN` shares, then a bounded
    minimisation about the best one. At a minimum time from a moving start no interval
    can take the extra time of the servo grid alone; the jerk optimum at the grid's T
    moved a few milliseconds between the last two intervals and very little elsewhere.
    """
    h = np.asarray(intervals, dtype=float)
    pair = duration - h.sum() + h[first] + h[first + 1]
    # Neither below the minimum interval, which moving onto the limits would raise (and T).
    least = model.problem.min_interval / pair
    bounds = (max(SPLIT_BOUNDS[0], least), min(SPLIT_BOUNDS[1], 1 - least))

    def split(share):
        moved = h.copy()
        moved[first] = share * pair
        moved[first + 1] = pair - moved[first]
        return moved

    def worst(share):
        return np.abs(model.limit_ratios(split(share))).max()
    shares = np.linspace(*bounds, SPLIT_SCAN)
    values = [worst(share) for share in shares]
    best = int(np.argmin(values))
    refined = minimize_scalar(worst, bounds=(shares[max(best - 1, 0)],
                                             shares[min(best + 1, SPLIT_SCAN - 1)]),
                              method='bounded', options={'xatol': SPLIT_TOLERANCE})
    return split(refined.x if refined.fun < values[best] else shares[best])


def stretched_within_limits(model: IntervalModel, intervals, margin: float):
    """
    Return ``intervals`` (s) stretched in time until every limit holds, or None.

    For a point moved onto its active rows (:func:`onto_active_rows`) that is a KKT point
    but still a little beyond a limit (at most :data:`STRETCH_BAND`): its active rows nearly
    dependent, which the truncated least-norm steps meet only in the least-squares sense.
    Stretching every interval by c divides a velocity ratio by c, an acceleration ratio by
    c^2 and a jerk ratio by c^3 at rest, and nearly so from a moving start: c is the worst
    ratio, or its square or cube where that is not enough (:data:`STRETCHES`), so T grows
    by about 0.1 % at most; then c is bisected (:data:`BISECTIONS`) until the worst ratio
    is within :data:`ON_LIMIT` x ``margin`` of 1 (a minimum time has a limit active).
    Checked on the rows of ``model``; the planner verifies the spline.
    """
    h = np.asarray(intervals, dtype=float)

    def worst(stretch):
        return np.abs(model.limit_ratios(h * stretch)).max()
    excess = worst(1.0)
    if excess <= 1.0:
        return h
    if excess > 1 + STRETCH_BAND:
        return None
    low, high = 1.0, excess
    at_high = worst(high)
    for _ in range(STRETCHES - 1):
        if at_high <= 1.0:
            break
        low, high = high, high * excess
        at_high = worst(high)
    if at_high > 1.0:
        return None
    return h * _bisected(worst, low, high, at_high, margin,
                         lambda low, high: np.sqrt(low * high))


def towards_within_limits(model: IntervalModel, beyond, within, margin: float):
    """
    Return the point (s) nearest ``beyond`` on the segment to ``within`` meeting every limit.

    ``beyond`` is a little beyond a limit, ``within`` meets every one: the segment is
    bisected (:data:`BISECTIONS`) until the worst ratio is within :data:`ON_LIMIT` x
    ``margin`` of 1, so that a limit is active.
    """
    beyond, within = (np.asarray(h, dtype=float) for h in (beyond, within))

    def worst(share):
        return np.abs(model.limit_ratios(beyond + share * (within - beyond))).max()
    share = _bisected(worst, 0.0, 1.0, worst(1.0), margin, lambda low, high: (low + high) / 2)
    return beyond + share * (within - beyond)


def _bisected(worst, low, high, at_high, margin, middle_of):
    """
    Return ``high`` moved towards ``low`` while ``worst`` of it stays within the limits.

    ``worst(high)`` (``at_high``) is at most 1 and ``worst(low)`` above it; halves
    :data:`BISECTIONS` times at most, at ``middle_of(low, high)``, until the worst ratio
    at ``high`` is within :data:`ON_LIMIT` x ``margin`` of 1.
    """
    for _ in range(BISECTIONS):
        if at_high >= 1 - ON_LIMIT * margin:
            break
        middle = middle_of(low, high)
        at_middle = worst(middle)
        if at_middle <= 1.0:
            high, at_high = middle, at_middle
        else:
            low = middle
    return high


def _least_norm_step(model, h, ratios, aim, basis=None):
    """
    Return the least-norm step (s) that moves the near-active rows to ``aim`` (linearised).

    Truncated at :data:`SINGULAR_CUTOFF`; within the span of ``basis``'s columns if given.
    """
    active = np.abs(ratios) > 1 - ACTIVE_BAND
    jacobian = model.limit_ratios_and_jacobian(h)[1][active]
    target = np.sign(ratios[active]) * aim - ratios[active]
    if basis is None:
        return np.linalg.lstsq(jacobian, target, rcond=SINGULAR_CUTOFF)[0]
    return basis @ np.linalg.lstsq(jacobian @ basis, target, rcond=SINGULAR_CUTOFF)[0]


def _halved(model, h, step, accept, duration=None):
    """
    Return the intervals and ratios of ``h + step``, the step halved until ``accept``.

    ``accept`` takes the worst ratio; at most :data:`HALVINGS` halvings, else None. With
    ``duration``, each trial is scaled back to that T.
    """
    problem = model.problem
    for _ in range(HALVINGS + 1):
        trial = np.maximum(h + step, problem.min_interval)
        if duration is not None:
            trial *= duration / trial.sum()
        ratios = model.limit_ratios(trial)
        if accept(np.abs(ratios).max()):
            return trial, ratios
        step = step / 2
    return None


def stationarity(model: IntervalModel, intervals) -> float:
    """
    Return the KKT residual of the minimum time at ``intervals``, relative to |grad T|.

    The least ||grad T + sum of multipliers x gradients of the active rows and bounds||
    over non-negative multipliers, divided by |grad T| = sqrt(K): 0 at a KKT point.
    """
    problem = model.problem
    h = np.asarray(intervals, dtype=float)
    ratios, jacobian = model.limit_ratios_and_jacobian(h)
    active = np.abs(ratios) >= 1 - STATIONARITY_BAND
    rows = np.sign(ratios[active])[:, None] * jacobian[active]
    at_bound = h - problem.min_interval <= 1e-9 * problem.min_interval
    gradients = np.hstack([rows.T, -np.eye(h.size)[:, at_bound]])
    gradient = np.ones(h.size)
    if gradients.shape[1] == 0:
        return 1.0
    with np.errstate(invalid='ignore', over='ignore'):
        multipliers = nnls(gradients, -gradient)[0]
        residual = np.linalg.norm(gradients @ multipliers + gradient) / np.sqrt(h.size)
    return float(residual) if np.isfinite(residual) else np.inf

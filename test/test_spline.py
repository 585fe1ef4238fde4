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

"""The virtual-knot spline (paper Eq. 1-10): continuity, end conditions, exact gradients."""
from jerk_planner.core import sampling
from jerk_planner.core.constraints import limit_ratio_jacobian, limit_ratios
from jerk_planner.core.objective import jerk_integral, jerk_integral_gradient
from jerk_planner.core.problem import Boundary, Limits
from jerk_planner.core.sampling import sample, sampled_peaks
from jerk_planner.core.spline import solve_spline, spline_sensitivity
import numpy as np
import pytest
from scipy.interpolate import CubicSpline

POINT_COUNTS = [2, 3, 4, 7, 25]


def _case(point_count, joint_count=3, seed=0):
    rng = np.random.default_rng(seed + point_count)
    waypoints = rng.normal(size=(point_count, joint_count))
    intervals = rng.uniform(0.3, 2.0, point_count + 1)
    boundary = Boundary(*rng.normal(size=(4, joint_count)))
    return waypoints, intervals, boundary


@pytest.mark.parametrize('point_count', POINT_COUNTS)
def test_passes_through_real_points_only(point_count):
    waypoints, intervals, boundary = _case(point_count)
    spline = solve_spline(waypoints, intervals, boundary)
    real = np.r_[0, 2:point_count, point_count + 1]
    np.testing.assert_allclose(spline.positions[real], waypoints, atol=1e-12)
    poly = spline.ppoly()
    np.testing.assert_allclose(poly(spline.times[real]), waypoints, atol=1e-9)


@pytest.mark.parametrize('point_count', POINT_COUNTS)
def test_boundary_conditions_hold(point_count):
    waypoints, intervals, boundary = _case(point_count)
    spline = solve_spline(waypoints, intervals, boundary)
    poly = spline.ppoly()
    T = spline.duration
    np.testing.assert_allclose(poly(0.0, 1), boundary.start_velocity, atol=1e-9)
    np.testing.assert_allclose(poly(0.0, 2), boundary.start_acceleration, atol=1e-9)
    np.testing.assert_allclose(poly(T, 1), boundary.end_velocity, atol=1e-9)
    np.testing.assert_allclose(poly(T, 2), boundary.end_acceleration, atol=1e-9)


@pytest.mark.parametrize('point_count', POINT_COUNTS)
def test_continuous_up_to_acceleration_at_every_knot(point_count):
    waypoints, intervals, boundary = _case(point_count)
    spline = solve_spline(waypoints, intervals, boundary)
    poly = spline.ppoly()
    inner = spline.times[1:-1]
    scale = 1 + np.abs(spline.accelerations).max()
    for nu in range(3):
        left = poly(inner - 1e-9, nu)
        right = poly(inner + 1e-9, nu)
        np.testing.assert_allclose(left, right, atol=1e-6 * scale, err_msg=f'derivative {nu}')


@pytest.mark.parametrize('point_count', POINT_COUNTS)
def test_agrees_with_scipy_clamped_cubic_spline(point_count):
    """An independent construction: scipy's clamped spline through the solved knots."""
    waypoints, intervals, boundary = _case(point_count)
    spline = solve_spline(waypoints, intervals, boundary)
    oracle = CubicSpline(spline.times, spline.positions,
                         bc_type=((1, boundary.start_velocity), (1, boundary.end_velocity)))
    times = np.linspace(0, spline.duration, 2001)
    poly = spline.ppoly()
    for nu in range(4):
        np.testing.assert_allclose(poly(times, nu), oracle(times, nu), rtol=1e-9,
                                   atol=1e-9 * (1 + np.abs(oracle(times, nu)).max()))


def test_jerk_integral_matches_quadrature():
    waypoints, intervals, boundary = _case(5)
    spline = solve_spline(waypoints, intervals, boundary)
    times = np.linspace(0, spline.duration, 400001)
    numeric = np.trapezoid(spline.ppoly()(times, 3)**2, times, axis=0).sum()
    assert jerk_integral(spline) == pytest.approx(numeric, rel=1e-4)


def _central_difference(function, intervals, step=1e-6):
    columns = []
    for k in range(intervals.size):
        up, down = intervals.copy(), intervals.copy()
        up[k] += step
        down[k] -= step
        columns.append((function(up) - function(down)) / (2 * step))
    return np.stack(columns, axis=-1)


@pytest.mark.parametrize('point_count', [2, 3, 6])
def test_sensitivities_match_finite_differences(point_count):
    waypoints, intervals, boundary = _case(point_count)
    spline = solve_spline(waypoints, intervals, boundary)
    sensitivity = spline_sensitivity(spline, boundary)
    for name in ('positions', 'accelerations', 'velocities', 'jerks'):
        numeric = _central_difference(
            lambda h: getattr(solve_spline(waypoints, h, boundary), name), intervals)
        exact = np.moveaxis(getattr(sensitivity, name), 1, 2)
        np.testing.assert_allclose(exact, numeric, atol=1e-6 * (1 + np.abs(numeric).max()),
                                   err_msg=name)


@pytest.mark.parametrize('point_count', [2, 4, 9])
def test_objective_and_constraint_gradients_match_finite_differences(point_count):
    waypoints, intervals, boundary = _case(point_count)
    limits = Limits([1, 2, 3], [2, 3, 4], [5, 6, 7])
    spline = solve_spline(waypoints, intervals, boundary)
    sensitivity = spline_sensitivity(spline, boundary)
    numeric = _central_difference(
        lambda h: np.array(jerk_integral(solve_spline(waypoints, h, boundary))), intervals)
    np.testing.assert_allclose(jerk_integral_gradient(spline, sensitivity), numeric,
                               rtol=1e-6)
    numeric_rows = _central_difference(
        lambda h: limit_ratios(solve_spline(waypoints, h, boundary), limits), intervals)
    np.testing.assert_allclose(limit_ratio_jacobian(spline, sensitivity, limits),
                               numeric_rows, atol=1e-6 * (1 + np.abs(numeric_rows).max()))


@pytest.mark.parametrize('period, block', [(0.001, 8192), (0.0007, 8192), (0.001, 7)])
def test_samples_are_the_piecewise_polynomial_and_their_peaks_the_largest(
        period, block, monkeypatch):
    """Each derivative as scipy's PPoly evaluates it; T off the grid is the last sample."""
    monkeypatch.setattr(sampling, 'BLOCK_SAMPLES', block)
    rng = np.random.default_rng(4)
    boundary = Boundary(*(rng.normal(size=3) for _ in range(4)))
    spline = solve_spline(rng.normal(size=(5, 3)), rng.uniform(0.2, 0.9, 6), boundary)
    samples = sample(spline, period)
    assert samples.times[-1] == spline.duration
    poly = spline.ppoly()
    for order, values in enumerate((samples.positions, samples.velocities,
                                    samples.accelerations, samples.jerks)):
        np.testing.assert_allclose(values, poly(samples.times, order), rtol=1e-12, atol=1e-12)
    limits = Limits(np.ones(3), np.ones(3), np.ones(3))
    expected = [np.abs(x).max(axis=0)
                for x in (samples.velocities, samples.accelerations, samples.jerks)]
    np.testing.assert_array_equal(sampled_peaks(samples, limits).values, expected)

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

"""Helpers the test modules share: random problems and the check of a plan's samples."""

from jerk_planner import bench
from jerk_planner.core.problem import Boundary, Limits, Problem
from jerk_planner.core.sampling import sample
import numpy as np
import pytest


def random_problem(rng, point_count, joint_count=3, at_rest=True, **kwargs):
    """Return random-walk via points, limits of 1-3, boundary states unless ``at_rest``."""
    waypoints = np.cumsum(rng.normal(size=(point_count, joint_count)), axis=0)
    limits = Limits(rng.uniform(1, 3, joint_count), rng.uniform(1, 3, joint_count),
                    rng.uniform(1, 3, joint_count))
    boundary = None
    if not at_rest:
        boundary = Boundary(*(rng.uniform(-0.3, 0.3, size=(4, joint_count))))
    return Problem(waypoints, limits, boundary=boundary, **kwargs)


def smooth_problem(point_count, time_factor, **kwargs):
    """Random smooth via points at ``time_factor`` x the Eq. 20 shape's feasible time."""
    return bench.smooth_problem(point_count, minimum_time=False, time_factor=time_factor,
                                **kwargs)


def assert_within_limits_on_samples(result):
    """Limits on every servo-period sample, independently of the plan's own peaks."""
    samples = sample(result.spline, result.problem.servo_period)
    assert samples.times[0] == 0 and samples.times[-1] == pytest.approx(result.execution_time)
    assert np.all(np.diff(samples.times) <= result.problem.servo_period + 1e-12)
    limits = result.problem.limits
    for values, limit in ((samples.velocities, limits.velocity),
                          (samples.accelerations, limits.acceleration),
                          (samples.jerks, limits.jerk)):
        assert np.all(np.abs(values) <= limit)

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
The minimum-time problems the planner node solves online, recorded from a seed.

A user who sends a PoseArray every few instruction cycles gets, with the platform
configuration (20 ms cycle, ``extend_time``), a minimum-time solve per request from a
moving start: the previous plan's state at the takeover becomes the first via point and the
start velocity and acceleration (:func:`.request.plan_request`). :func:`roll_requests`
simulates that sequence in process (3-6 poses rolling 0.5-4 deg about home, alternating
direction, each request taking over 0.10-0.15 s after the previous plan's start) and
returns the minimum-time problem of every request, so that the tests, the CLI and the
bench time the same problems the node gets.
"""

from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

from .planner_settings import PlannerSettings
from .problem import Boundary, Mode, Problem
from .request import MotionState, plan_request
from .stewart import StewartGeometry, strokes

#: Poses per request, and the roll of a request's last pose about home, deg.
POSE_COUNTS = (3, 6)
ROLL_RANGE_DEG = (0.5, 4.0)
#: When the next request takes over, s after the running plan's start.
TAKEOVER_RANGE = (0.10, 0.15)


def roll_poses(geometry: StewartGeometry, start_deg: float, end_deg: float, count: int):
    """Strokes (m) of ``count`` poses rolling about x from ``start_deg`` to ``end_deg``."""
    roll = np.radians(np.linspace(start_deg, end_deg, count + 1)[1:])
    quaternions = Rotation.from_euler('x', roll[:, None]).as_quat()
    positions = np.tile(geometry.home_position, (count, 1))
    return strokes(geometry, positions, quaternions)


def minimum_time_problem(settings: PlannerSettings, waypoints, start: MotionState) -> Problem:
    """Return the minimum-time problem of a request taking over at ``start``."""
    zeros = np.zeros(waypoints.shape[1])
    return Problem(np.vstack([start.positions, waypoints]), settings.limits,
                   mode=Mode.MIN_TIME,
                   boundary=Boundary(start.velocities, start.accelerations, zeros, zeros),
                   min_interval=settings.min_interval, servo_period=settings.servo_period,
                   joint_names=settings.joint_names,
                   max_execution_time=settings.max_execution_time)


def roll_requests(settings: PlannerSettings, count: int, seed: int = 0,
                  takeover=TAKEOVER_RANGE, poses=POSE_COUNTS) -> list[Problem]:
    """
    Return the minimum-time problems of ``count`` consecutive roll requests.

    Each request's plan comes from :func:`.request.plan_request` with ``settings``, as in
    the node, so each problem starts from the state the previous plan commands at its
    takeover. The problems depend on the planner only through those earlier plans.
    ``takeover``: the range of the takeover, s after the previous plan's start;
    ``poses``: of the poses per request (:data:`TAKEOVER_RANGE`, :data:`POSE_COUNTS`).
    """
    geometry = settings.platform
    rng = np.random.default_rng(seed)
    zeros = np.zeros(len(settings.joint_names))
    start = MotionState(zeros, zeros, zeros)
    roll = 0.0
    problems = []
    for index in range(count):
        target = (-1) ** index * rng.uniform(*ROLL_RANGE_DEG)
        count_of_poses = int(rng.integers(poses[0], poses[1] + 1))
        waypoints = roll_poses(geometry, roll, target, count_of_poses)
        roll = target
        problems.append(minimum_time_problem(settings, waypoints, start))
        running = plan_request(replace(settings, solver_time_budget=0.0), waypoints,
                               start=start, cycle=settings.instruction_cycle)
        start = MotionState.of_plan(running, rng.uniform(*takeover))
    return problems

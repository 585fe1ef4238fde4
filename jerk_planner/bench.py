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
``make bench``: the planner's speed and quality beside baselines, run in one process.

Every row runs its baseline side by side on the same problem; times are medians of
repeated runs (wall clock, shared machine: read the ratios, not the absolute values).
"""

import argparse
import dataclasses
import json
from pathlib import Path
import statistics
import time

import numpy as np

from .core.planner import minimum_feasible_time, plan
from .core.problem import Limits, Mode, Problem
from .core.problem_file import load_problem
from .core.sqp import SolverOptions
from .report import table
from .resources import config_path


def smooth_problem(point_count: int, joint_count: int = 6, seed: int = 0) -> Problem:
    """Random smooth via points (a random walk in each joint) at 1.5 x the minimum time."""
    rng = np.random.default_rng(seed)
    waypoints = np.cumsum(rng.normal(scale=0.2, size=(point_count, joint_count)), axis=0)
    limits = Limits(np.full(joint_count, 1.0), np.full(joint_count, 2.0),
                    np.full(joint_count, 5.0))
    problem = Problem(waypoints, limits, mode=Mode.MIN_TIME)
    return dataclasses.replace(problem, mode=Mode.FIXED_TIME,
                               execution_time=1.5 * minimum_feasible_time(problem))


def _median_time(function, repeats):
    times, result = [], None
    for _ in range(repeats):
        started = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - started)
    return statistics.median(times), result


def solver_rows(repeats: int):
    """Exact-gradient SLSQP against SLSQP with finite differences on the same model."""
    problems = [('Case A', load_problem(config_path('gasparetto_6dof.yaml')))]
    problems += [(f'random K={k}', smooth_problem(k)) for k in (4, 10, 30)]
    rows = []
    for name, problem in problems:
        ours_time, ours = _median_time(lambda: plan(problem), repeats)
        fd_time, fd = _median_time(
            lambda: plan(problem, options=SolverOptions(finite_differences=True)),
            max(1, repeats // 2))
        rows.append({'problem': name, 'via_points': problem.waypoints.shape[0],
                     'ours_s': ours_time, 'finite_difference_s': fd_time,
                     'speedup': fd_time / ours_time, 'ours_objective': ours.objective,
                     'finite_difference_objective': fd.objective,
                     'ours_status': ours.status.value,
                     'finite_difference_status': fd.status.value})
    return rows


def message_rows(repeats: int):
    """Time a 10 s, 1 ms, 6-joint trajectory: numpy CDR against rclpy message objects."""
    from rclpy.serialization import serialize_message
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from builtin_interfaces.msg import Duration
    from .cdr import encode_joint_trajectory
    count = 10_001
    rng = np.random.default_rng(0)
    q, v, a = rng.normal(size=(3, count, 6))
    offsets = np.arange(count, dtype=np.int64) * 1_000_000
    names = [f'leg_{i}' for i in range(1, 7)]

    def with_rclpy():
        message = JointTrajectory(joint_names=names)
        message.points = [JointTrajectoryPoint(
            positions=q[i].tolist(), velocities=v[i].tolist(), accelerations=a[i].tolist(),
            time_from_start=Duration(sec=int(t // 10**9), nanosec=int(t % 10**9)))
            for i, t in enumerate(offsets.tolist())]
        return serialize_message(message)

    ours, data = _median_time(lambda: encode_joint_trajectory(
        names, '', 0, offsets, q, v, a), repeats)
    baseline, _ = _median_time(with_rclpy, max(1, repeats // 2))
    return [{'message': '10,001 points x 6 joints', 'ours_s': ours, 'rclpy_s': baseline,
             'speedup': baseline / ours, 'bytes': len(data)}]


def main(argv=None):
    parser = argparse.ArgumentParser(prog='jerk-planner-bench', description=__doc__)
    parser.add_argument('--repeats', type=int, default=7)
    parser.add_argument('--out', default='runs/bench.json')
    args = parser.parse_args(argv)
    rows = solver_rows(args.repeats)
    print('Solver speed: exact gradients vs finite differences (SLSQP, same model)')
    print(table(['problem', 'K', 'ours [ms]', 'FD [ms]', 'FD / ours', 'objective ours',
                 'objective FD', 'status ours / FD'],
                [[r['problem'], r['via_points'], f"{r['ours_s'] * 1e3:.1f}",
                  f"{r['finite_difference_s'] * 1e3:.1f}", f"{r['speedup']:.1f}x",
                  f"{r['ours_objective']:.6g}", f"{r['finite_difference_objective']:.6g}",
                  f"{r['ours_status']} / {r['finite_difference_status']}"] for r in rows]))
    messages = message_rows(args.repeats)
    print('\nBuilding and serializing a trajectory message')
    print(table(['message', 'numpy CDR [ms]', 'rclpy objects + serialize [ms]', 'ratio'],
                [[r['message'], f"{r['ours_s'] * 1e3:.1f}", f"{r['rclpy_s'] * 1e3:.1f}",
                  f"{r['speedup']:.0f}x"] for r in messages]))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({'solver': rows, 'messages': messages}, indent=2))
    print(f'\nwrote {out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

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
import contextlib
import dataclasses
import itertools
import json
from pathlib import Path
import statistics
import time

import numpy as np

from . import thread_policy
from .codec.cdr import decode_joint_trajectory
from .config_files import config_path
from .core.planner import (compile_solvers, minimum_feasible_time, minimum_time_from, plan,
                           prepare_solvers, proportional_intervals, scaled_feasible_time)
from .core.problem import Limits, Mode, Problem
from .core.problem_file import load_problem, read_yaml
from .core.sampling import sampled_peaks
from .core.solvers import full_space
from .core.solvers.sqp import SolverOptions
from .tables import count_range, markdown_table, table


#: The reduced formulation (SLSQP over h with exact gradients), run beside the default.
REDUCED = SolverOptions(formulation='reduced')


def smooth_problem(point_count: int, joint_count: int = 6, seed: int = 0,
                   minimum_time: bool = True, time_factor: float = 1.5,
                   limits=(1.0, 2.0, 5.0), boundary=None) -> Problem:
    """
    Random smooth via points (a random walk in each joint) at ``time_factor`` x a feasible T.

    That time is the minimum feasible T, or, with ``minimum_time`` False (long paths,
    where the minimum-time solve itself takes minutes), the T at which the intervals of
    paper Eq. 20 meet every limit by time scaling (a feasible start for the solver).
    ``limits`` are the velocity, acceleration and jerk limit of every joint.
    """
    rng = np.random.default_rng(seed)
    waypoints = np.cumsum(rng.normal(scale=0.2, size=(point_count, joint_count)), axis=0)
    limits = Limits(*(np.full(joint_count, limit) for limit in limits))
    # A thousand via points at these limits take some 2300 s: beyond the default bound on
    # T (and the 2.3 million samples it means), which this bench lifts on purpose.
    problem = Problem(waypoints, limits, mode=Mode.MIN_TIME, boundary=boundary,
                      max_execution_time=1e4)
    if minimum_time:
        duration = minimum_feasible_time(problem)
    else:
        duration = scaled_feasible_time(problem, proportional_intervals(problem))
    return dataclasses.replace(problem, mode=Mode.FIXED_TIME,
                               execution_time=time_factor * duration)


def _median_time(function, repeats):
    times, result = [], None
    for _ in range(repeats):
        started = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - started)
    return statistics.median(times), result


def solver_rows(repeats: int):
    """
    Time the default solver against SLSQP with finite differences on the same model.

    The reduced SLSQP with exact gradients (the default before the full-space solver) runs
    beside them. The default's first call at a size builds its solver; the median is warm.
    """
    problems = [('Case A', load_problem(config_path('gasparetto_6dof.yaml')))]
    problems += [(f'random K={k}', smooth_problem(k)) for k in (4, 10, 30)]
    fd_options = SolverOptions(finite_differences=True)
    rows = []
    for name, problem in problems:
        plan(problem)
        ours_time, ours = _median_time(lambda: plan(problem), repeats)
        reduced_time, reduced = _median_time(lambda: plan(problem, options=REDUCED),
                                             repeats)
        fd_time, fd = _median_time(lambda: plan(problem, options=fd_options),
                                   max(1, repeats // 2))
        rows.append({'problem': name, 'via_points': problem.waypoints.shape[0],
                     'ours_s': ours_time, 'reduced_s': reduced_time,
                     'finite_difference_s': fd_time, 'speedup': fd_time / ours_time,
                     'ours_objective': ours.objective, 'reduced_objective': reduced.objective,
                     'finite_difference_objective': fd.objective,
                     'ours_status': ours.status.value,
                     'finite_difference_status': fd.status.value})
    return rows


SCALE = (30, 100, 300, 1000)
#: Above this many via points the reduced SLSQP (K^3) would take over a minute.
REDUCED_MAX_POINTS = 300
#: The reduced SLSQP of the long-path rows may run this long: at K = 300 it stopped at the
#: default 200 iterations 2.4e-5 above the optimum, and converges in 299 (3.6e-10).
REDUCED_LONG = SolverOptions(formulation='reduced', max_iterations=1000)


def scale_rows(repeats: int = 3):
    """
    Time the default solver (here IPOPT in full space) against the reduced SLSQP.

    The default solver's first call at a size builds its IPOPT solver (cold: the cache is
    emptied before each of ``repeats`` calls, median); the median of as many calls that
    reuse it is warm (one cold call took 0.32-0.65 s at K = 300 on the shared machine). The
    reduced SLSQP runs once, up to 1000 iterations, where it fits in a minute. The growth
    exponent is
    log(t_K / t_prev) / log(K / K_prev) of the cold times.
    """
    def cold_plan(problem):
        full_space.forget_solvers()
        return plan(problem)

    rows = []
    for k in SCALE:
        problem = smooth_problem(k, minimum_time=False)
        cold_s, cold = _median_time(lambda: cold_plan(problem), repeats)
        warm_s, _ = _median_time(lambda: plan(problem), repeats)
        row = {'problem': f'random K={k}', 'via_points': k, 'T_s': problem.execution_time,
               'ours_cold_s': cold_s, 'ours_warm_s': warm_s, 'ours_objective': cold.objective,
               'ours_status': cold.status.value,
               'ours_within_limits_on_samples': cold.feasible}
        if rows:
            previous = rows[-1]
            row['growth_exponent'] = float(np.log(cold_s / previous['ours_cold_s'])
                                           / np.log(k / previous['via_points']))
        if k <= REDUCED_MAX_POINTS:
            reduced_s, reduced = _median_time(
                lambda: plan(problem, options=REDUCED_LONG), 1)
            row.update(reduced_s=reduced_s, reduced_objective=reduced.objective,
                       reduced_status=reduced.status.value,
                       relative_difference=(cold.objective - reduced.objective)
                       / reduced.objective)
        else:
            row['note'] = 'reduced SLSQP not run: about 15 minutes at its K^3 growth'
        rows.append(row)
    return rows


def _quality(samples, limits):
    peaks = sampled_peaks(samples, limits)
    jerk_integral = float(np.sum(np.trapezoid(samples.jerks**2, samples.times, axis=0)))
    held = np.all(peaks.ratios <= 1 + 1e-6, axis=1)
    ends = np.concatenate([samples.velocities[[0, -1]], samples.accelerations[[0, -1]]])
    return {'jerk_integral': jerk_integral, 'peak_jerk_ratio': float(peaks.ratios[2].max()),
            'starts_and_ends_at_rest': bool(np.all(np.abs(ends) <= 1e-9)),
            'limits_held': {k: bool(h) for k, h in zip(('velocity', 'acceleration', 'jerk'),
                                                       held)},
            'duration_s': float(samples.times[-1])}


def quality_rows():
    """Integral of jerk^2, peak jerk and limits at the same T, every method on 1 ms."""
    from .baselines import (cubic_spline_samples, proportional_times, ruckig_samples,
                            toppra_samples, uniform_times)
    problems = [('Case A', load_problem(config_path('gasparetto_6dof.yaml'))),
                ('random K=10', smooth_problem(10)), ('random K=30', smooth_problem(30))]
    rows = []
    for name, problem in problems:
        waypoints, limits = problem.waypoints, problem.limits
        duration, period = float(problem.execution_time), problem.servo_period
        methods = {
            'jerk-optimal': lambda: plan(problem).samples,
            'cubic, uniform knots': lambda: cubic_spline_samples(
                uniform_times(waypoints, duration), waypoints, period),
            'cubic, proportional knots': lambda: cubic_spline_samples(
                proportional_times(waypoints, duration), waypoints, period),
            'TOPP-RA, retimed': lambda: toppra_samples(waypoints, limits, duration, period),
            'Ruckig, stop at each point': lambda: ruckig_samples(waypoints, limits, duration,
                                                                 period)}
        for method, make in methods.items():
            rows.append({'problem': name, 'T_s': duration, 'method': method,
                         **_quality(make(), limits)})
    return rows


def minimum_time_rows():
    """Minimum T under v, a, j limits: ours against Ruckig (stops) and TOPP-RA (no jerk)."""
    from .baselines import ruckig_minimum_time, toppra_minimum_time, toppra_samples
    problems = [('Case A', load_problem(config_path('gasparetto_6dof.yaml'))),
                ('random K=4', smooth_problem(4)), ('random K=10', smooth_problem(10))]
    rows = []
    for name, problem in problems:
        ours = plan(dataclasses.replace(problem, mode=Mode.MIN_TIME, execution_time=None))
        toppra_time = toppra_minimum_time(problem.waypoints, problem.limits)
        toppra = _quality(toppra_samples(problem.waypoints, problem.limits, toppra_time,
                                         problem.servo_period), problem.limits)
        rows.append({'problem': name, 'ours_s': ours.execution_time,
                     'ours_status': ours.status.value,
                     'ruckig_s': ruckig_minimum_time(problem.waypoints, problem.limits),
                     'toppra_s': toppra_time,
                     'toppra_peak_jerk_ratio': toppra['peak_jerk_ratio']})
    return rows


#: The node's own minimum-time problems (``jerk-planner record-requests``), in the checkout.
NODE_REQUESTS = Path(__file__).resolve().parent.parent / 'test' / 'data' / 'node_requests'
#: Random interval shapes (besides the solver's own starts) of the multi-start reference.
REFERENCE_STARTS = 12
#: A fixed-time request at this multiple of the reference's minimum T.
FIXED_TIME_FACTOR = 1.02
#: The node-request rows' formulations: the default, the same with the dense SQP
#: interpreted by casadi rather than compiled, IPOPT in full space without the dense SQP in
#: front, and reduced SLSQP.
FORMULATIONS = {'default': SolverOptions(), 'interpreted': SolverOptions(compiled=False),
                'full_space': SolverOptions(formulation='full_space'), 'reduced': REDUCED}
#: The dense SQP's sizes (intervals, of 6 joints) compiled before the bench runs: the node's
#: own (its requests of 1-6 poses and the recorded ones).
COMPILED_INTERVALS = range(3, 10)


def reference_minimum_time(problem: Problem, seed: int = 0) -> np.ndarray:
    """
    Return the shortest verified T of many local solves (a slow reference, bench only).

    IPOPT from the time-scaled proportional shape, uniform intervals and
    :data:`REFERENCE_STARTS` random shapes (Dirichlet, T from 0.5 to 2 x the scaled one),
    and the planner's own answer; returns the intervals (s) of the shortest.
    """
    rng = np.random.default_rng(seed)
    count = problem.interval_count
    shape = proportional_intervals(problem)
    duration = scaled_feasible_time(problem, shape)
    starts = [shape * duration, np.full(count, duration / count)]
    starts += [rng.dirichlet(np.full(count, 2.0)) * duration * rng.uniform(0.5, 2.0)
               for _ in range(REFERENCE_STARTS)]
    found = [minimum_time_from(problem, start) for start in starts]
    own = plan(problem)
    if own.feasible:
        found.append(own.spline.intervals)
    return min((h for h in found if h is not None), key=np.sum)


def reference_objective(problem: Problem, intervals) -> float:
    """Return the lowest jerk integral of every formulation, from two starts each."""
    objectives = [plan(problem, initial_intervals=start, options=SolverOptions(
        formulation=formulation)) for formulation in ('dense_sqp', 'full_space', 'reduced')
        for start in (None, intervals)]
    return min(result.objective for result in objectives if result.feasible)


@contextlib.contextmanager
def _busy_cores():
    """Run one CPU-bound process per core beside the block (a loaded machine)."""
    import os
    import subprocess
    import sys
    busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(os.cpu_count() or 1)]
    try:
        yield
    finally:
        for process in busy:
            process.kill()
            process.wait()


def _timed(function):
    started = time.perf_counter()
    result = function()
    return time.perf_counter() - started, result


def recorded_requests(directory=NODE_REQUESTS, count=None) -> list[Problem]:
    """Return the recorded node requests (``jerk-planner record-requests``), in order."""
    return [load_problem(path) for path in sorted(Path(directory).glob('request_*.yaml'))[
        :count]]


#: The early takeovers: 4-pose requests each taking over this long after the previous
#: plan started, s, about as long as the node took to answer the one before (the latency
#: rows send the next request once the plan has arrived).
EARLY_TAKEOVER = 0.03


def early_takeovers(count=None) -> list[Problem]:
    """
    Return the minimum-time problems of 200 4-pose requests taking over 30 ms in.

    Generated from seed 0 with the platform settings (:func:`.node_requests.roll_requests`),
    as the node latency rows send them rather than the recorded ones (0.10-0.15 s).
    """
    from .core.node_requests import roll_requests
    from .core.planner_settings import PlannerSettings
    from .core.poses import ros_parameters
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(
        config_path('stewart_platform.yaml'))))
    return roll_requests(settings, count or 200, seed=0,
                         takeover=(EARLY_TAKEOVER, EARLY_TAKEOVER), poses=(4, 4))


def node_request_rows(problems, formulations=FORMULATIONS):
    """
    Time node requests: min_time, and fixed_time at 1.02 x the minimum T.

    Each of ``formulations`` (the default first) runs on every problem side by side, on a
    quiet machine and with one busy process per core; each is checked against the
    multi-start reference (T within 0.1 % or one servo period; objective within 1e-6
    relative).
    """
    prepare_solvers(problems[0].joint_count, sorted({p.interval_count for p in problems}))
    references = [reference_minimum_time(problem) for problem in problems]
    fixed = [dataclasses.replace(problem, mode=Mode.FIXED_TIME,
                                 execution_time=FIXED_TIME_FACTOR * h.sum())
             for problem, h in zip(problems, references)]
    objectives = [reference_objective(problem, h) for problem, h in zip(fixed, references)]
    rows = []
    for load in ('quiet', 'loaded'):
        with _busy_cores() if load == 'loaded' else contextlib.nullcontext():
            for name, options in formulations.items():
                timed = [_timed(lambda: plan(problem, options=options)) for problem in problems]
                timed_fixed = [_timed(lambda: plan(problem, options=options))
                               for problem in fixed]
                rows.append(_node_request_row(name, load, problems, references, objectives,
                                              timed, timed_fixed))
    return rows


def _node_request_row(name, load, problems, references, objectives, timed, timed_fixed):
    times = np.array([seconds for seconds, _ in timed]) * 1e3
    fixed_times = np.array([seconds for seconds, _ in timed_fixed]) * 1e3
    excess = np.array([result.execution_time - h.sum() if result.feasible else np.inf
                       for (_, result), h in zip(timed, references)])
    allowed = np.array([max(1e-3 * h.sum(), p.servo_period)
                        for p, h in zip(problems, references)])
    objective_gap = np.array([result.objective / reference - 1 if result.feasible else np.inf
                              for (_, result), reference in zip(timed_fixed, objectives)])
    worst = int(np.argmax(excess / np.array([h.sum() for h in references])))
    return {'formulation': name, 'load': load, 'problems': len(problems),
            'min_time_ms': _percentiles(times),
            'min_time_at_reference': int(np.sum(excess <= allowed * (1 + 1e-9))),
            'min_time_worst_ratio': float(timed[worst][1].execution_time
                                          / references[worst].sum()),
            'min_time_worst_request': worst,
            'fixed_time_ms': _percentiles(fixed_times),
            'fixed_time_at_reference': int(np.sum(objective_gap <= 1e-6))}


def _node_request_table(rows):
    """Return the header and rows of a table of :func:`node_request_rows`."""
    default = {r['load']: r for r in rows if r['formulation'] == 'default'}
    return (['formulation', 'load', 'min_time p50 / p99 / max [ms]', 'p50 / default p50',
             'T at the reference', 'worst T / reference', 'fixed_time p50 / p99 / max [ms]',
             'p50 / default p50', 'objective at the reference'],
            [[r['formulation'], r['load'],
              ' / '.join(f'{v:.1f}' for v in r['min_time_ms'].values()),
              f"{r['min_time_ms']['p50'] / default[r['load']]['min_time_ms']['p50']:.1f}x",
              f"{r['min_time_at_reference']} of {r['problems']}",
              f"{r['min_time_worst_ratio']:.2f} (request {r['min_time_worst_request']})",
              ' / '.join(f'{v:.1f}' for v in r['fixed_time_ms'].values()),
              f"{r['fixed_time_ms']['p50'] / default[r['load']]['fixed_time_ms']['p50']:.1f}x",
              f"{r['fixed_time_at_reference']} of {r['problems']}"] for r in rows])


def _percentiles(values):
    return dict(zip(('p50', 'p99', 'max'), map(float, np.percentile(values, [50, 99, 100]))))


#: Planner settings the latency is measured with: the paper's 20 ms instruction cycle (4
#: poses then cannot be reached in time, so extend_time also solves for the minimum
#: feasible T), and T = 4 s shared by paper Eq. 20 (a fixed-time solve only).
LATENCY_TIMINGS = (('20 ms cycle (extend_time)', []),
                   ('T = 4 s (fixed time)', ['-p', 'instruction_cycle:=0.0']))


def latency_rows(requests: int):
    """
    Time a PoseArray published -> JointTrajectory received, another process, DDS.

    Received means the serialized message arrived (a raw subscription): decoding 4,000
    points into rclpy objects is the client's cost, not the planner's.
    """
    return [dict(row, timing=label) for label, arguments in LATENCY_TIMINGS
            for row in _latency_rows(requests, arguments)]


@contextlib.contextmanager
def _running_nodes(arguments, servo=False):
    """
    Start a planner (and a mock servo) on this run's DDS domain; yield a client and a folder.

    The nodes' logs are kept only where a run failed (the error names the folder).
    """
    import os
    import shutil
    import tempfile
    from .demo import Client
    from .processes import isolated_environment, start_node, stop_node, this_process_in
    params = config_path('stewart_platform.yaml')
    work = Path(tempfile.mkdtemp(prefix='jerk_planner_bench_'))
    env = isolated_environment(work / 'ros_log', int(os.environ.get('ROS_DOMAIN_ID', '77')))
    with this_process_in(env):
        nodes = [start_node('ros.planner_node', ['--params-file', str(params), *arguments], env,
                            work / 'planner.log')]
        if servo:
            nodes.append(start_node('ros.mock_servo_node', [
                '-p', f'output_dir:={work}', '-p', 'bag_name:=bag', '-p', 'settle_time:=0.1'],
                env, work / 'servo.log'))
        client = Client(decode_plans=False)
        try:
            yield client, work
        except Exception as error:
            error.add_note(f'node logs: {work}')
            raise
        finally:
            client.close()
            for node in nodes:
                stop_node(node)
    shutil.rmtree(work, ignore_errors=True)


def _latency_rows(requests: int, arguments):
    """:func:`latency_rows` for one planner started with ``arguments``."""
    from trajectory_msgs.msg import JointTrajectory
    from .core.poses import load_platform
    from .demo import pose_request, roll_request, send_until_acknowledged
    from .processes import wait_until
    from .ros.planner_node import TRAJECTORY_QOS
    geometry = load_platform(config_path('stewart_platform.yaml'))
    period = read_yaml(config_path('stewart_platform.yaml'))['jerk_planner']['ros__parameters'][
        'servo_period']
    rows = []
    with _running_nodes(['-p', "state_topic:=''", *arguments]) as (
            client, _):
        arrivals, plans = [], []

        def received_plan(data):
            arrivals.append(time.perf_counter())
            plans.append(data)
        client.node.create_subscription(JointTrajectory, '/jerk_planner/joint_trajectory',
                                        received_plan, TRAJECTORY_QOS, raw=True)
        home = pose_request(geometry.home_position[None, :], np.array([[0, 0, 0, 1.0]]))
        send_until_acknowledged(client, client.poses, home, 30.0)
        rng = np.random.default_rng(0)
        for count in (4, 100):
            latencies, refused, timed_plans = [], [], []
            for index in range(requests):
                amplitude = rng.uniform(1, 3) * (-1) ** index
                request = roll_request(geometry, amplitude * np.sin(
                    np.linspace(0, np.pi / 2, count + 1)[1:]))
                answers, received = len(client.planner_messages), len(arrivals)
                started = time.perf_counter()
                client.poses.publish(request)
                client.wait(lambda: len(client.planner_messages) > answers, 60.0,
                            "the plan's diagnostics")
                # A refused request has no plan: it is counted, not timed.
                if not wait_until(lambda: len(arrivals) > received, 5.0, client.spin):
                    refused.append(client.planner_messages[-1])
                    continue
                latencies.append(arrivals[-1] - started)
                timed_plans.append(plans[-1])
            rows.append({'poses': count, 'requests': requests, 'refused': refused,
                         'jerk_integral_p50': float(np.median([
                             _sampled_jerk_integral(data, period) for data in timed_plans])),
                         'p50_ms': float(np.percentile(latencies, 50) * 1e3),
                         'p99_ms': float(np.percentile(latencies, 99) * 1e3),
                         'max_ms': float(np.max(latencies) * 1e3)})
    return rows


def _sampled_jerk_integral(data: bytes, period: float) -> float:
    """Return ∫ jerk² dt summed over joints of a serialized plan sampled every ``period`` s."""
    accelerations = decode_joint_trajectory(data).accelerations
    return float(np.sum(np.diff(accelerations, axis=0)**2) / period)


#: The load of the service rows: PoseArrays of 4 poses per second, and the period of the
#: replan and the GetParameters calls, s.
FLOOD_RATE = 200
REPLAN_PERIOD = 0.1
PARAMETER_PERIOD = 0.02


def service_rows(seconds: float = 10.0):
    """
    Time the planner's services while it plans: replan and GetParameters round trips.

    Two loads: for ``seconds`` / 3 a 2000-pose request being planned (in parts, about 5 s
    of solving), with GetParameters every :data:`PARAMETER_PERIOD` s (a replan would
    preempt it); then for ``seconds``, :data:`FLOOD_RATE` 4-pose requests a second, each
    preempting the one being planned, with replan every :data:`REPLAN_PERIOD` s as well.
    The client sends from timers and times answers in their done callbacks, so that it
    does not load the two cores it shares with the planner by polling.
    """
    from geometry_msgs.msg import PoseArray
    from rcl_interfaces.srv import GetParameters
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory
    from .core.poses import load_platform
    from .demo import roll_request, send_until_acknowledged
    from .processes import wait_until
    from .ros.planner_node import TRAJECTORY_QOS
    geometry = load_platform(config_path('stewart_platform.yaml'))

    long_request = roll_request(geometry, 3 * np.sin(np.linspace(0, 20 * np.pi, 2000)))
    short_requests = [roll_request(geometry, np.linspace(0.5, 2.0, 4) * (-1) ** i)
                      for i in range(2)]
    rows = []
    with _running_nodes(['-p', "state_topic:=''"]) as (client, _):
        send_until_acknowledged(client, client.poses, short_requests[0], 30.0)
        # A node of its own on its own executor: the demo client's subscriptions to every
        # diagnostic and plan would queue the answers behind them.
        node = client.rclpy.create_node('jerk_planner_bench_services')
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        published = []
        node.create_subscription(JointTrajectory, '/jerk_planner/joint_trajectory',
                                 published.append, TRAJECTORY_QOS, raw=True)
        requests = node.create_publisher(PoseArray, '/jerk_planner/waypoints', 10)
        services = {'replan': (node.create_client(Trigger, '/jerk_planner/replan'),
                               Trigger.Request, REPLAN_PERIOD),
                    'get_parameters': (node.create_client(
                        GetParameters, '/jerk_planner/get_parameters'),
                        lambda: GetParameters.Request(names=['execution_time']),
                        PARAMETER_PERIOD)}
        wait_until(lambda: all(c.service_is_ready() for c, _, _ in services.values())
                   and requests.get_subscription_count() > 0, 30.0,
                   lambda timeout: executor.spin_once(timeout_sec=timeout))
        for load, flood in (('a 2000-pose request planning', False),
                            (f'{FLOOD_RATE} requests/s', True)):
            names = ('replan', 'get_parameters') if flood else ('get_parameters',)
            times = {name: [] for name in names}
            outstanding, planned, plans_before = [0], [0], len(published)
            timers = []

            def call(name):
                service, request, _ = services[name]
                sent = time.perf_counter()
                outstanding[0] += 1

                def done(future):
                    times[name].append(time.perf_counter() - sent)
                    planned[0] += name == 'replan' and future.result().success
                    outstanding[0] -= 1
                service.call_async(request()).add_done_callback(done)

            for name in names:
                timers.append(node.create_timer(services[name][2],
                                                lambda name=name: call(name)))
            if flood:
                count = itertools.count()
                timers.append(node.create_timer(1 / FLOOD_RATE, lambda: requests.publish(
                    short_requests[next(count) % 2])))
            else:
                requests.publish(long_request)
            ends = time.perf_counter() + (seconds if flood else seconds / 3)
            while time.perf_counter() < ends:
                executor.spin_once(timeout_sec=ends - time.perf_counter())
            for timer in timers:
                node.destroy_timer(timer)
            if not wait_until(lambda: outstanding[0] == 0, 30.0,
                              lambda timeout: executor.spin_once(timeout_sec=timeout)):
                raise RuntimeError('a service call had no answer in 30 s')
            for name, values in times.items():
                rows.append({'load': load, 'service': name, 'calls': len(values),
                             'plans_published': len(published) - plans_before,
                             'planned': planned[0] if name == 'replan' else None,
                             **{f'{k}_ms': v * 1e3 for k, v in _percentiles(values).items()}})
        executor.shutdown()
        node.destroy_node()
    return rows


#: Horizons of the stream rows, in instruction cycles (the default is 3).
STREAM_HORIZONS = (2, 3, 4, 5, 8)


def stream_rows(runs: int, poses: int = 80):
    """
    Share of stream horizons the planner node publishes on time, per ``stream.horizon``.

    A 2 deg roll streamed as ``poses`` PoseStamped at the 20 ms cycle, back and forth,
    ``runs`` times per horizon, to a planner and a mock servo over DDS; the lead is
    50 ms or ``horizon - 1`` cycles, whichever is shorter.
    """
    from geometry_msgs.msg import PoseStamped
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParametersAtomically
    from .core.poses import load_platform
    from .demo import published_on_time, roll_stream, send_until_acknowledged, stream_pose
    from .demo import stream_poses, wait_for_stream_end
    geometry = load_platform(config_path('stewart_platform.yaml'))
    rows = []
    with _running_nodes([], servo=True) as (client, _):
        publisher = client.node.create_publisher(PoseStamped, '/jerk_planner/pose_stream', 50)
        setter = client.node.create_client(SetParametersAtomically,
                                           '/jerk_planner/set_parameters_atomically')
        client.wait(setter.service_is_ready, 30.0, 'the parameter service')
        # A pose in a foreign frame is refused at once: once its refusal is heard, the
        # planner has discovered this publisher too.
        send_until_acknowledged(client, publisher, stream_pose(
            geometry.home_position, [0, 0, 0, 1.0], frame_id='bench_discovery'), 30.0)
        angle = 0.0
        for horizon in STREAM_HORIZONS:
            lead = min(0.05, (horizon - 1) * 0.02)
            future = setter.call_async(SetParametersAtomically.Request(parameters=[
                Parameter(name='stream.horizon', value=ParameterValue(
                    type=ParameterType.PARAMETER_INTEGER, integer_value=horizon)),
                Parameter(name='stream.lead_time', value=ParameterValue(
                    type=ParameterType.PARAMETER_DOUBLE, double_value=lead))]))
            client.wait(future.done, 30.0, 'the parameters')
            shares = []
            for _ in range(runs):
                target = -2.0 if angle > 0 else 2.0
                first, answers = len(client.plan_stamps), len(client.planner_messages)
                sent = stream_poses(client, publisher, roll_stream(geometry, angle, target,
                                                                   poses), 0.02)
                angle = target
                wait_for_stream_end(client, answers)
                shares.append(published_on_time(client.plan_stamps[first:], sent, lead, 1))
            rows.append({'horizon_cycles': horizon, 'lag_ms': horizon * 20.0,
                         'lead_ms': lead * 1e3, 'poses': poses, 'runs': runs,
                         'published_on_time': shares})
    return rows


def message_rows(repeats: int):
    """Time a 10 s, 1 ms, 6-joint trajectory: numpy CDR against rclpy message objects."""
    from rclpy.serialization import serialize_message
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from builtin_interfaces.msg import Duration
    from .codec.cdr import encode_joint_trajectory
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


def _sections(args):
    """Run every comparison; yield (title, headers, rows, data key, data) per table."""
    rows = solver_rows(args.repeats)
    yield ('Solver speed: the default (dense SQP up to 16 intervals at a fixed T, else IPOPT '
           'in full space) and reduced SLSQP with exact gradients against SLSQP with finite '
           'differences (same model); each time includes the verification on the 1 ms '
           'samples',
           ['problem', 'K', 'ours [ms]', 'reduced [ms]', 'FD [ms]', 'FD / ours',
            'objective ours', 'objective reduced', 'objective FD', 'status ours / FD'],
           [[r['problem'], r['via_points'], f"{r['ours_s'] * 1e3:.1f}",
             f"{r['reduced_s'] * 1e3:.1f}", f"{r['finite_difference_s'] * 1e3:.1f}",
             f"{r['speedup']:.1f}x", f"{r['ours_objective']:.9g}",
             f"{r['reduced_objective']:.9g}", f"{r['finite_difference_objective']:.9g}",
             f"{r['ours_status']} / {r['finite_difference_status']}"] for r in rows],
           'solver', rows)
    scale = scale_rows()
    yield ('Long paths: the default solver (IPOPT in full space) against reduced SLSQP, same '
           'problems (finite differences not run: over a minute beyond K = 30)',
           ['problem', 'ours cold [s]', 'ours warm [s]', 'growth K^x', 'reduced [s]',
            'reduced / ours cold', 'objective ours', 'relative difference', 'status'],
           [[r['problem'], f"{r['ours_cold_s']:.3f}", f"{r['ours_warm_s']:.3f}",
             f"{r['growth_exponent']:.2f}" if 'growth_exponent' in r else '-',
             f"{r['reduced_s']:.2f}" if 'reduced_s' in r else r['note'],
             f"{r['reduced_s'] / r['ours_cold_s']:.1f}x" if 'reduced_s' in r else '-',
             f"{r['ours_objective']:.9g}",
             f"{r['relative_difference']:.1e}" if 'reduced_s' in r else '-',
             r['ours_status']] for r in scale],
           'scale', scale)
    quality = quality_rows()
    yield ('Quality at the same execution time T (1 ms samples)',
           ['problem', 'T [s]', 'method', '∫ jerk²', 'peak jerk / limit',
            'limits held v / a / j', 'v, a = 0 at both ends'],
           [[r['problem'], f"{r['T_s']:.3f}", r['method'], f"{r['jerk_integral']:.4g}",
             f"{r['peak_jerk_ratio']:.3g}",
             ' / '.join('yes' if h else 'NO' for h in r['limits_held'].values()),
             'yes' if r['starts_and_ends_at_rest'] else 'NO (a jumps)'] for r in quality],
           'quality', quality)
    minimum = minimum_time_rows()
    yield ('Minimum execution time under the limits',
           ['problem', 'ours min_time [s]', 'Ruckig, stop at each [s]',
            'TOPP-RA, v and a only [s]', 'TOPP-RA peak jerk / limit'],
           [[r['problem'], f"{r['ours_s']:.4g} ({r['ours_status']})", f"{r['ruckig_s']:.4g}",
             f"{r['toppra_s']:.4g}", f"{r['toppra_peak_jerk_ratio']:.3g}"] for r in minimum],
           'minimum_time', minimum)
    requests = node_request_rows(recorded_requests(count=args.node_requests))
    yield ("The node's own requests (test/data/node_requests: moving starts, reversals, "
           'T near its minimum): min_time and fixed_time at 1.02 x the minimum, against a '
           'multi-start reference; quiet and with one busy process per core',
           *_node_request_table(requests), 'node_requests', requests)
    early = node_request_rows(early_takeovers(count=args.node_requests),
                              {'default': FORMULATIONS['default']})
    yield ('Early takeovers (4-pose requests taking over 30 ms into the previous plan, as the '
           'latency rows below send them): the default formulation as above',
           *_node_request_table(early), 'early_takeovers', early)
    messages = message_rows(args.repeats)
    yield ('Building and serializing a trajectory message',
           ['message', 'numpy CDR [ms]', 'rclpy objects + serialize [ms]', 'ratio'],
           [[r['message'], f"{r['ours_s'] * 1e3:.1f}", f"{r['rclpy_s'] * 1e3:.1f}",
             f"{r['speedup']:.0f}x"] for r in messages],
           'messages', messages)
    latency = latency_rows(args.latency_requests)
    yield ('Node latency: PoseArray published -> JointTrajectory received (DDS, localhost)',
           ['timing', 'poses', 'requests', 'refused', 'p50 [ms]', 'p99 [ms]', 'max [ms]',
            'plan ∫ jerk² p50 [m²/s⁵]'],
           [[r['timing'], r['poses'], r['requests'], len(r['refused']), f"{r['p50_ms']:.1f}",
             f"{r['p99_ms']:.1f}", f"{r['max_ms']:.1f}", f"{r['jerk_integral_p50']:.4g}"]
            for r in latency],
           'latency', latency)
    services = service_rows()
    yield ("The planner's services while it plans (DDS, localhost): round trips of replan "
           f'every {REPLAN_PERIOD * 1e3:g} ms and GetParameters every '
           f'{PARAMETER_PERIOD * 1e3:g} ms',
           ['load', 'service', 'calls', 'p50 [ms]', 'p99 [ms]', 'max [ms]',
            'replans planned (the rest superseded)', 'plans published'],
           [[r['load'], r['service'], r['calls'], f"{r['p50_ms']:.1f}", f"{r['p99_ms']:.1f}",
             f"{r['max_ms']:.1f}", '-' if r['planned'] is None else r['planned'],
             r['plans_published']]
            for r in services],
           'services', services)
    streams = stream_rows(args.stream_runs)
    yield ('Streaming in the node: a 2 deg roll, 80 PoseStamped at 20 ms, planner and servo '
           'over DDS; share of the horizons published on time, per run',
           ['stream.horizon [cycles]', 'lag [ms]', 'lead [ms]', 'published on time',
            'lowest'],
           [[r['horizon_cycles'], f"{r['lag_ms']:g}", f"{r['lead_ms']:g}",
             ', '.join(f'{share:.2f}' for share in r['published_on_time']),
             f"{min(r['published_on_time']):.2f}"] for r in streams],
           'streams', streams)


def machine() -> dict:
    """Return what ran the bench: the date, CPU model and count, the solver libraries."""
    import datetime
    import os
    import platform
    import casadi
    import scipy
    model = next((line.split(':', 1)[1].strip()
                  for line in Path('/proc/cpuinfo').read_text().splitlines()
                  if line.startswith('model name')), platform.processor()) if Path(
                      '/proc/cpuinfo').exists() else platform.processor()
    return {'date': datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d %H:%M UTC'),
            'cpu': model, 'cores': os.cpu_count(), 'python': platform.python_version(),
            'numpy': np.__version__, 'scipy': scipy.__version__, 'casadi': casadi.__version__}


def benchmark_page(host: dict, sections) -> str:
    """Return the docs page of one run: the machine, then every table."""
    lines = ['# Benchmark', '',
             f'Written by `make bench` on {host["date"]}: {host["cpu"]}, {host["cores"]} '
             f'cores, Python {host["python"]}, numpy {host["numpy"]}, scipy '
             f'{host["scipy"]}, casadi {host["casadi"]}; one BLAS thread; the dense SQP '
             f'compiled for {count_range(host["dense_sqp_compiled"])} intervals of 6 '
             'joints (interpreted beyond, and in the rows named so). Times are medians '
             'of repeated runs on a shared machine: read the ratios, not the absolute '
             'values. Every row runs its baseline side by side in the same process; '
             '`runs/bench.json` has every number.', '']
    for title, headers, rows in sections:
        lines += [f'## {title}', '', markdown_table(headers, rows), '']
    return '\n'.join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(prog='jerk-planner-bench', description=__doc__)
    parser.add_argument('--repeats', type=int, default=7)
    parser.add_argument('--out', default='runs/bench.json')
    parser.add_argument('--page', default='docs/benchmark.md',
                        help='the docs page this run writes')
    parser.add_argument('--latency-requests', type=int, default=200)
    parser.add_argument('--stream-runs', type=int, default=3)
    parser.add_argument('--node-requests', type=int, default=None,
                        help='use the first N recorded node requests (default all)')
    args = parser.parse_args(argv)
    thread_policy.apply()
    host = machine()
    started = time.perf_counter()
    statuses = compile_solvers(6, COMPILED_INTERVALS)
    host['dense_sqp_compiled'] = [count for count, status in statuses.items()
                                  if status != 'failed']
    print(f"dense SQP compiled for {host['dense_sqp_compiled']} intervals "
          f'({time.perf_counter() - started:.1f} s)', flush=True)
    data, tables = {'machine': host}, []
    for title, headers, rows, key, values in _sections(args):
        print(f'\n{title}\n{table(headers, rows)}', flush=True)
        tables.append((title, headers, rows))
        data[key] = values
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=2))
    page = Path(args.page)
    page.parent.mkdir(parents=True, exist_ok=True)
    page.write_text(benchmark_page(host, tables))
    print(f'\nwrote {out} and {page}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

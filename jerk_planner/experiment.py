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
``jerk-planner experiment``: the paper's tracking experiment (Sec. III, Eq. 21), in process.

The 10 deg sin(pi t) roll about the home pose, two periods, 20 ms instruction cycle, 1 ms
servo cycle, from rest to rest. Every planner gets the same 201 poses with the platform's
parameters (``config/stewart_platform.yaml``):

- ``cubic_spline``: the paper's baseline, a clamped cubic spline through the instruction
  points at uniform 20 ms knots;
- ``free_optimum``: the jerk optimum over the whole path with free knot times (Eq. 13-14);
- ``m_part``: the paper's M-part scheme (Eq. 11-12), parts of 4 cycles, junctions on time;
- ``anchored_0ms``, ``anchored_2ms``, ``anchored_5ms``: every via point within 0, 2 or 5 ms
  of its nominal time, except within ``FREE_ENDS`` of the start and end, where the
  reference's own velocity steps cannot be followed under the jerk limit;
- ``streaming_3``, ``streaming_8``: the receding-horizon planner of
  :mod:`~jerk_planner.core.streaming`, the poses arriving one per cycle, the command
  lagging by 3 cycles (the node's default) or 8 (:data:`STREAMS`).

All go through the same actuator model with its committed default parameters
(:class:`~jerk_planner.core.servo_model.ActuatorParameters`, chosen before any comparison),
each into a bag in the mock servo's format, which ``jerk-planner analyze`` reads.
"""

from dataclasses import replace
import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from .bags.bag import remove_bag
from .bags.bag_analysis import analyze_bag, comparison_text
from .bags.servo_log import open_servo_bag, write_limits, write_step, write_trajectory
from .baselines import cubic_spline_samples
from .config_files import config_path
from .core.planner_settings import PlannerSettings
from .core.poses import load_platform, roll_trajectory, ros_parameters
from .core.problem_file import read_yaml
from .core.request import plan_request
from .core.servo_model import ActuatorParameters, ServoModel
from .core.stewart import check_reachable, forward_kinematics
from .core.streaming import run_stream, StreamSettings
from .tables import table

START_NS = 1_700_000_000 * 1_000_000_000


def run_in_process(directory, names, samples, limits, actuator, period, message):
    """Track ``samples`` with the actuator model and write a servo bag; return its path."""
    bag = open_servo_bag(directory)
    write_limits(bag, START_NS, limits, message)
    write_trajectory(bag, START_NS, names, 'base_link', samples)
    model = ServoModel(actuator, period, samples.positions[0])
    period_ns = int(round(period * 1e9))
    for k in range(samples.times.size):
        command = (samples.positions[k], samples.velocities[k], samples.accelerations[k])
        step = model.step(*command)
        write_step(bag, START_NS + k * period_ns, names, command,
                   model.feedforward_force(command[1], command[2]), step)
    bag.close()
    return Path(directory)


def reference_roll_error(geometry, analysis, amplitude_deg=10.0, frequency=0.5, delay=0.0,
                         duration=4.0):
    """Actual roll minus the reference 10 deg sin(pi t) at ``delay`` s earlier, deg."""
    run = analysis.run
    _, quaternions = forward_kinematics(geometry,
                                        run.actual_positions + geometry.home_leg_lengths)
    roll = Rotation.from_quat(quaternions).as_euler('xyz', degrees=True)[:, 0]
    reference_time = np.clip(run.times - delay, 0.0, duration)
    return roll - amplitude_deg * np.sin(2 * np.pi * frequency * reference_time)


#: Seconds at each end of the reference where anchored plans keep free knot times.
FREE_ENDS = 0.3
#: The streaming planner's settings in the experiment.
#: The streaming planners: the node's default lag of 3 cycles, and 8, which leaves the
#: start's velocity step more room.
STREAMS = {f'streaming_{horizon}': StreamSettings(cycle=0.02, horizon=horizon, lead=0.01)
           for horizon in (3, 8)}
#: Planners in the order of the table.
PLANNERS = ('cubic_spline', 'free_optimum', 'm_part', 'anchored_0ms', 'anchored_2ms',
            'anchored_5ms', *STREAMS)
#: The paper's figures for its two planners: max and mean roll error, deg.
PAPER = {'m_part': (0.47, 0.11), 'cubic_spline': (0.64, 0.18)}


def _plans(settings, times, strokes):
    """Plan with every planner: samples, lag behind the reference, largest knot shift (s)."""
    period = settings.servo_period
    candidates = {'cubic_spline': (cubic_spline_samples(times, strokes, period), 0.0, 0.0)}
    variants = {'free_optimum': replace(settings, part_size=0),
                'm_part': settings}
    for tolerance in (0, 2, 5):
        variants[f'anchored_{tolerance}ms'] = replace(
            settings, timing='anchored', retiming_tolerance=tolerance * 1e-3,
            retiming_free_ends=FREE_ENDS)
    for name, variant in variants.items():
        result = plan_request(variant, strokes, cycle=float(times[1] - times[0]))
        if not result.feasible:
            raise RuntimeError(f'{name}: {result.message}')
        candidates[name] = (result.samples, 0.0, result.max_retiming)
    streams = {name: run_stream(strokes, stream, settings.limits, period,
                                settings.min_interval) for name, stream in STREAMS.items()}
    for name, stream in streams.items():
        candidates[name] = (stream.samples, stream.delay, None)
    return candidates, streams


def run(out_dir, params=None) -> dict:
    """
    Run every planner; write bags, a plot, ``summary.json`` and ``timing.json`` into ``out_dir``.

    ``summary.json`` holds only what the planners and the actuator model compute, so it is
    the same on a quiet and on a loaded machine; the wall time of the streaming solves,
    which is not, goes to ``timing.json``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    params = params or config_path('stewart_platform.yaml')
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(params)))
    geometry = load_platform(params)
    times, positions, quaternions = roll_trajectory(geometry)
    strokes = check_reachable(geometry, positions, quaternions)
    period = settings.servo_period
    candidates, streams = _plans(settings, times, strokes)
    replaced = [name for name in candidates if remove_bag(out_dir / name)]
    if replaced:
        print(f'replacing the bags of an earlier experiment in {out_dir}', flush=True)
    actuator = ActuatorParameters()
    results = {}
    for name, (samples, delay, retiming) in candidates.items():
        bag = run_in_process(out_dir / name, settings.joint_names, samples, settings.limits,
                             actuator, period, name)
        analysis = analyze_bag(bag, geometry)
        error = reference_roll_error(geometry, analysis)
        middle = (analysis.run.times > FREE_ENDS + 0.2) & (
            analysis.run.times < times[-1] - FREE_ENDS - 0.2)
        report = analysis.report
        results[name] = {
            'bag': name, 'analysis': analysis,
            'roll_error_max_deg': float(report.pose.rotation_max_deg[0]),
            'roll_error_mean_deg': float(report.pose.rotation_mean_deg[0]),
            'reference_roll_error_max_deg': float(np.abs(error).max()),
            'reference_roll_error_mean_deg': float(np.abs(error).mean()),
            'reference_roll_error_middle_max_deg': float(np.abs(error[middle]).max()),
            'tracking_error_max_mm': float(report.error_max.max() * 1e3),
            'tracking_error_mean_mm': float(report.error_mean.mean() * 1e3),
            'peak_jerk': float(report.peaks[2].max()),
            'peak_jerk_ratio': float(report.ratios[2].max()),
            'jerk_integral': float(report.jerk_integral.sum()),
            'duration_s': float(samples.times[-1])}
        if retiming is not None:
            results[name]['max_knot_shift_ms'] = retiming * 1e3
        if delay:
            delayed = reference_roll_error(geometry, analysis, delay=delay)
            results[name]['delay_s'] = delay
            results[name]['delayed_reference_roll_error_max_deg'] = float(
                np.abs(delayed).max())
            results[name]['delayed_reference_roll_error_mean_deg'] = float(
                np.abs(delayed).mean())
            results[name]['delayed_reference_roll_error_middle_max_deg'] = float(
                np.abs(delayed[middle & (analysis.run.times > delay + FREE_ENDS + 0.2)]).max())
        if name in PAPER:
            results[name]['paper_roll_error_max_deg'] = PAPER[name][0]
            results[name]['paper_roll_error_mean_deg'] = PAPER[name][1]
    from .plotting import plot_analysis
    plot_analysis([results[n]['analysis'] for n in ('m_part', 'cubic_spline')],
                  out_dir / 'experiment.png')
    summary = {name: {k: v for k, v in values.items() if k != 'analysis'}
               for name, values in results.items()}
    timing = {}
    for name, stream in streams.items():
        iterations = np.array([result.iterations for result in stream.plans])
        summary[name].update(
            solve_iterations_p50=float(np.median(iterations)),
            solve_iterations_max=int(iterations.max()), horizon_cycles=STREAMS[name].horizon,
            lead_ms=STREAMS[name].lead * 1e3, plans=len(stream.plans), dropped=stream.dropped,
            stalls=stream.stalls)
        timing[name] = {'solve_time_p50_ms': float(np.median(stream.solve_times) * 1e3),
                        'solve_time_p99_ms': float(np.percentile(stream.solve_times, 99) * 1e3),
                        'solve_time_max_ms': float(stream.solve_times.max() * 1e3)}
    summary['actuator'] = {k: getattr(actuator, k) for k in actuator.__dataclass_fields__}
    summary['actuator']['resonance_hz'] = actuator.resonance_hz
    (out_dir / 'summary.json').write_text(json.dumps(summary, indent=2))
    (out_dir / 'timing.json').write_text(json.dumps(timing, indent=2))
    summary['timing'] = timing
    summary['comparison'] = comparison_text(results['m_part']['analysis'],
                                            results['cubic_spline']['analysis'])
    return summary


ROWS = (('roll error vs own command, max [deg]', 'roll_error_max_deg'),
        ('roll error vs own command, mean [deg]', 'roll_error_mean_deg'),
        ('roll error vs reference, max [deg]', 'reference_roll_error_max_deg'),
        ('roll error vs reference, mean [deg]', 'reference_roll_error_mean_deg'),
        (f'vs reference, max over {FREE_ENDS + 0.2:g}-{4 - FREE_ENDS - 0.2:g} s [deg]',
         'reference_roll_error_middle_max_deg'),
        ('vs reference delayed by its lag, max [deg]', 'delayed_reference_roll_error_max_deg'),
        ('vs reference delayed by its lag, mean [deg]',
         'delayed_reference_roll_error_mean_deg'),
        (f'delayed, max over {FREE_ENDS + 0.2:g} s after its start to '
         f'{4 - FREE_ENDS - 0.2:g} s [deg]', 'delayed_reference_roll_error_middle_max_deg'),
        ('largest via-point shift from its nominal time [ms]', 'max_knot_shift_ms'),
        ('actuator tracking error, max [mm]', 'tracking_error_max_mm'),
        ('peak |jerk| [m/s³] (ratio to limit)', 'peak_jerk'),
        ('∫ jerk² summed over legs [m²/s⁵]', 'jerk_integral'))


def summary_table(summary) -> str:
    """Return the table: one row per quantity, one column per planner."""
    rows = []
    for label, key in ROWS:
        row = [label]
        for name in PLANNERS:
            values = summary[name]
            if key not in values:
                row.append('-')
                continue
            cell = f'{values[key]:.3g}'
            if key == 'peak_jerk':
                cell += f' ({values["peak_jerk_ratio"]:.2f})'
            if f'paper_{key}' in values:
                cell += f' (paper {values[f"paper_{key}"]:g})'
            row.append(cell)
        rows.append(row)
    return table(['quantity', *PLANNERS], rows)


def main(out_dir='runs/experiment') -> int:
    summary = run(out_dir)
    print("The paper's experiment: 10 deg sin(pi t) roll, 201 poses at 20 ms, servo 1 ms")
    print(summary_table(summary))
    for name in STREAMS:
        stream, timing = summary[name], summary['timing'][name]
        print(f'\n{name}: lag {stream["delay_s"] * 1e3:g} ms ({stream["horizon_cycles"]} '
              f'cycles), solve p50 {timing["solve_time_p50_ms"]:.1f} ms, '
              f'p99 {timing["solve_time_p99_ms"]:.1f} ms, '
              f'max {timing["solve_time_max_ms"]:.0f} ms (lead {stream["lead_ms"]:g} ms), '
              f'{stream["solve_iterations_p50"]:g} iterations p50; '
              f'{stream["plans"]} plans, {stream["dropped"]} dropped, {stream["stalls"]} stalls')
    print(f'bags and plot: {out_dir}')
    return 0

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
servo cycle, from rest to rest. Two planners get the same 201 poses: the jerk-optimal
planner with the platform's parameters (``config/stewart_platform.yaml``: in parts of 4
instruction cycles, each pose at its nominal time), and the paper's baseline, a plain cubic
spline through the instruction points at uniform 20 ms knots with clamped (rest) ends.
Both go through the same actuator model with its committed default parameters
(:class:`~jerk_planner.core.servo_model.ActuatorParameters`, chosen before any comparison),
each into a bag in the mock servo's format, which ``jerk-planner analyze`` reads.
"""

import json
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from .bag_analysis import analyze_bag, comparison_text
from .core.planner_settings import PlannerSettings
from .core.poses import load_platform, roll_trajectory, ros_parameters
from .core.problem_file import read_yaml
from .core.request import plan_request
from .core.sampling import sample_times, Samples
from .core.servo_model import ActuatorParameters, ServoModel
from .core.stewart import check_reachable, forward_kinematics
from .report import table
from .resources import config_path
from .servo_log import open_servo_bag, write_limits, write_step, write_trajectory

#: The paper's figures: max and mean roll error, deg.
PAPER = {'jerk_optimal': (0.47, 0.11), 'cubic_spline': (0.64, 0.18)}
START_NS = 1_700_000_000 * 1_000_000_000


def cubic_spline_samples(times, waypoints, period) -> Samples:
    """Sample the paper's baseline, a clamped cubic spline through the instruction points."""
    spline = CubicSpline(times, waypoints, bc_type='clamped')
    grid = sample_times(float(times[-1]), period)
    return Samples(grid, spline(grid), spline(grid, 1), spline(grid, 2), spline(grid, 3))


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


def reference_roll_error(geometry, analysis, amplitude_deg=10.0, frequency=0.5):
    """Actual roll minus the reference 10 deg sin(pi t) at the same instant, deg."""
    run = analysis.run
    _, quaternions = forward_kinematics(geometry,
                                        run.actual_positions + geometry.home_leg_lengths)
    roll = Rotation.from_quat(quaternions).as_euler('xyz', degrees=True)[:, 0]
    return roll - amplitude_deg * np.sin(2 * np.pi * frequency * run.times)


def run(out_dir, params=None) -> dict:
    """Run both planners; write bags, a plot and ``summary.json`` into ``out_dir``."""
    out_dir = Path(out_dir)
    params = params or config_path('stewart_platform.yaml')
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(params)))
    geometry = load_platform(params)
    times, positions, quaternions = roll_trajectory(geometry)
    strokes = check_reachable(geometry, positions, quaternions)
    period = settings.servo_period
    plan = plan_request(settings, strokes, cycle=0.02)
    if not plan.feasible:
        raise RuntimeError(f'the jerk-optimal plan failed: {plan.message}')
    candidates = {'jerk_optimal': plan.samples,
                  'cubic_spline': cubic_spline_samples(times, strokes, period)}
    actuator = ActuatorParameters()
    results = {}
    for name, samples in candidates.items():
        bag = run_in_process(out_dir / name, settings.joint_names, samples, settings.limits,
                             actuator, period, name)
        analysis = analyze_bag(bag, geometry)
        reference = np.abs(reference_roll_error(geometry, analysis))
        report = analysis.report
        results[name] = {
            'bag': str(bag), 'analysis': analysis,
            'roll_error_max_deg': float(report.pose.rotation_max_deg[0]),
            'roll_error_mean_deg': float(report.pose.rotation_mean_deg[0]),
            'reference_roll_error_max_deg': float(reference.max()),
            'reference_roll_error_mean_deg': float(reference.mean()),
            'tracking_error_max_mm': float(report.error_max.max() * 1e3),
            'tracking_error_mean_mm': float(report.error_mean.mean() * 1e3),
            'peak_jerk': float(report.peaks[2].max()),
            'peak_jerk_ratio': float(report.ratios[2].max()),
            'jerk_integral': float(report.jerk_integral.sum()),
            'paper_roll_error_max_deg': PAPER[name][0],
            'paper_roll_error_mean_deg': PAPER[name][1]}
    from .plotting import plot_analysis
    plot_analysis([results[n]['analysis'] for n in candidates], out_dir / 'experiment.png')
    summary = {name: {k: v for k, v in values.items() if k != 'analysis'}
               for name, values in results.items()}
    summary['actuator'] = {k: getattr(actuator, k) for k in actuator.__dataclass_fields__}
    summary['actuator']['resonance_hz'] = actuator.resonance_hz
    (out_dir / 'summary.json').write_text(json.dumps(summary, indent=2))
    summary['comparison'] = comparison_text(results['jerk_optimal']['analysis'],
                                            results['cubic_spline']['analysis'])
    return summary


ROWS = (('roll error vs own command, max [deg]', 'roll_error_max_deg',
         'paper_roll_error_max_deg'),
        ('roll error vs own command, mean [deg]', 'roll_error_mean_deg',
         'paper_roll_error_mean_deg'),
        ('roll error vs reference, max [deg]', 'reference_roll_error_max_deg', None),
        ('roll error vs reference, mean [deg]', 'reference_roll_error_mean_deg', None),
        ('actuator tracking error, max [mm]', 'tracking_error_max_mm', None),
        ('actuator tracking error, mean [mm]', 'tracking_error_mean_mm', None),
        ('peak |jerk| [m/s³] (ratio to 40)', 'peak_jerk', None),
        ('∫ jerk² summed over legs [m²/s⁵]', 'jerk_integral', None))


def summary_table(summary) -> str:
    rows = []
    for label, key, paper in ROWS:
        row = [label]
        for name in ('jerk_optimal', 'cubic_spline'):
            value = summary[name][key]
            cell = f'{value:.4g}'
            if key == 'peak_jerk':
                cell += f' ({summary[name]["peak_jerk_ratio"]:.2f})'
            if paper:
                cell += f' (paper {summary[name][paper]:g})'
            row.append(cell)
        rows.append(row)
    return table(['quantity', 'jerk-optimal', 'cubic spline'], rows)


def main(out_dir='runs/experiment') -> int:
    summary = run(out_dir)
    print("The paper's experiment: 10 deg sin(pi t) roll, 201 poses at 20 ms, servo 1 ms")
    print(summary_table(summary))
    print(f'\nbags: {summary["jerk_optimal"]["bag"]}, {summary["cubic_spline"]["bag"]}')
    print(f'plot: {Path(out_dir) / "experiment.png"}')
    return 0

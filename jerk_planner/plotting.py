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

"""Figures for plans and runs (matplotlib, Agg backend, imported only when plotting)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _save(plt, figure, path) -> Path:
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def plot_plan(plan, path, title: str = '', unit: str = 'unit') -> Path:
    """
    Position, velocity, acceleration and jerk of every joint, limits dashed.

    ``unit`` names the position unit in the axis labels (e.g. ``deg``, ``mm``, ``m``).
    """
    plt = _pyplot()
    samples = plan.samples
    limits = plan.problem.limits.as_rows()
    figure, axes = plt.subplots(4, 1, sharex=True, figsize=(9, 10))
    panels = ((samples.positions, f'position [{unit}]', None),
              (samples.velocities, f'velocity [{unit}/s]', limits[0]),
              (samples.accelerations, f'acceleration [{unit}/s²]', limits[1]),
              (samples.jerks, f'jerk [{unit}/s³]', limits[2]))
    for axis, (values, label, limit) in zip(axes, panels):
        lines = axis.plot(samples.times, values, linewidth=1)
        if limit is not None:
            for line, value in zip(lines, limit):
                axis.axhline(value, color=line.get_color(), linestyle=':', linewidth=0.8)
                axis.axhline(-value, color=line.get_color(), linestyle=':', linewidth=0.8)
        for knot in plan.spline.times:
            axis.axvline(knot, color='0.85', linewidth=0.6, zorder=0)
        axis.set_ylabel(label)
        axis.grid(True, alpha=0.3)
    axes[0].legend(plan.problem.joint_names, ncol=min(6, len(plan.problem.joint_names)),
                   fontsize='small')
    axes[-1].set_xlabel('time [s]')
    figure.suptitle(title or f'{plan.problem.mode.value}: T = {plan.execution_time:.4g} s, '
                    f'{plan.status.value}')
    return _save(plt, figure, path)


def _broken_at_gaps(run, *series):
    """Return the times and ``series`` with a NaN row at each feedback gap: no line across."""
    if run.feedback is None or not run.feedback.gaps:
        return (run.times, *series)
    starts = [int(np.argmin(np.abs(run.times - start))) + 1 for start, _ in run.feedback.gaps]
    return tuple(np.insert(np.asarray(values, dtype=float), starts, np.nan, axis=0)
                 for values in (run.times, *series))


def plot_analysis(analyses, path) -> Path:
    """Command and actual per actuator, tracking error, jerk and roll error over time."""
    plt = _pyplot()
    figure, axes = plt.subplots(4, 1, sharex=True, figsize=(10, 11))
    for index, analysis in enumerate(analyses):
        run, report = analysis.run, analysis.report
        style = '-' if index == 0 else '--'
        label = run.path.parent.name or run.path.name
        roll = report.pose.roll_error_deg if report.pose is not None else run.times
        times, commanded, actual, errors, roll = _broken_at_gaps(
            run, run.commanded_positions, run.actual_positions, report.errors, roll)
        axes[0].plot(times, commanded * 1e3, style, linewidth=0.9)
        axes[0].plot(times, actual * 1e3, ':', linewidth=0.9)
        axes[1].plot(times, errors * 1e3, style, linewidth=0.8)
        axes[2].plot(report.jerk_times, report.jerks, style, linewidth=0.8)
        if report.pose is not None:
            axes[3].plot(times, roll, style, linewidth=0.9, label=label)
    axes[0].set_ylabel('stroke, command (solid)\nand actual (dotted) [mm]')
    axes[1].set_ylabel('tracking error [mm]')
    axes[2].set_ylabel('command jerk [m/s³]')
    axes[3].set_ylabel('roll error [deg]')
    axes[3].legend(fontsize='small')
    axes[-1].set_xlabel('time since the first sample [s]')
    for axis in axes:
        axis.grid(True, alpha=0.3)
    return _save(plt, figure, path)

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
``jerk-planner analyze``: a bag's tracking error, command peaks and pose error.

Two kinds of bag: the mock servo's own (commanded, actual and error at every servo
period), and a real platform's, recorded with ``ros2 bag record -s mcap
/jerk_planner/joint_trajectory /joint_states``: the planner's plans and the drives'
``sensor_msgs/JointState`` at their own rate, matched in time by :mod:`.core.feedback`.

Reads with mcap_ros2 (not with the writer's encoder), front to back, so a bag whose
writer was killed is analysed up to its last flushed chunk, with a warning.
"""

from dataclasses import dataclass
import json
from pathlib import Path
import sys

import numpy as np

from .bag import BagError, read_messages
from ..codec.trajectory_messages import sampled_trajectory, time_nanoseconds
from ..core.feedback import FeedbackRun, GAP_PERIODS, match_feedback
from ..core.problem import Limits
from ..core.tracking import tracking_report, TrackingReport
from ..tables import table

COMMANDED = '/mock_servo/commanded'
ACTUAL = '/mock_servo/actual'
ERROR = '/mock_servo/tracking_error'
REQUIRED = (COMMANDED, ACTUAL)
#: A real platform's bag: the planner's command and the drives' feedback (defaults).
COMMAND_TOPIC = '/jerk_planner/joint_trajectory'
FEEDBACK_TOPIC = '/joint_states'


@dataclass(frozen=True)
class Run:
    """The servo log of one bag as arrays (SI), and the limits recorded with it."""

    path: Path
    joint_names: tuple
    times: np.ndarray
    commanded_positions: np.ndarray
    commanded_velocities: np.ndarray
    actual_positions: np.ndarray
    recorded_errors: np.ndarray
    limits: Limits | None
    truncated: bool
    feedback: FeedbackRun | None = None


def _feedback_summary(run) -> dict:
    feedback = run.feedback
    return {'samples_used': int(feedback.times.size), 'samples_total': feedback.samples_total,
            'rate_hz': 1.0 / feedback.feedback_period if feedback.feedback_period else 0.0,
            'gaps': [{'start_s': start, 'length_s': length} for start, length in feedback.gaps]}


def load_run(path) -> Run:
    """Read a servo bag; BagError naming what is missing if it is not one."""
    contents = read_messages(path, (COMMANDED, ACTUAL, ERROR, '/diagnostics'))
    missing = [topic for topic in REQUIRED if not contents.topics.get(topic)]
    if missing:
        raise BagError(f'{contents.path}: no messages on {", ".join(missing)} '
                       f'(not a mock_servo bag?)')
    commanded = [m for _, m in contents.topics[COMMANDED]]
    actual = [m for _, m in contents.topics[ACTUAL]]
    errors = [m for _, m in contents.topics.get(ERROR, [])]
    count = min(len(commanded), len(actual))
    stamps = np.array([time_nanoseconds(m.header.stamp) for m in commanded[:count]],
                      dtype=np.int64)
    times = (stamps - stamps[0]) * 1e-9
    names = tuple(commanded[0].name)
    return Run(contents.path, names, times,
               np.array([m.position for m in commanded[:count]]),
               np.array([m.velocity for m in commanded[:count]]),
               np.array([m.position for m in actual[:count]]),
               np.array([m.position for m in errors[:count]]) if errors else np.zeros((0,)),
               _recorded_limits(contents.topics.get('/diagnostics', [])), contents.truncated)


def load_feedback_run(path, command_topic=COMMAND_TOPIC, feedback_topic=FEEDBACK_TOPIC,
                      use_receive_time=False, limits=None) -> Run:
    """
    Read a platform's bag: plans on ``command_topic``, JointState on ``feedback_topic``.

    Feedback stamps are the messages' header stamps, or with ``use_receive_time`` the
    times the bag received them (for drivers that leave the stamps at zero). The limits
    are the ones recorded on ``/diagnostics`` when it was recorded, else ``limits``.
    """
    contents = read_messages(path, (command_topic, feedback_topic, '/diagnostics'))
    missing = [t for t in (command_topic, feedback_topic) if not contents.topics.get(t)]
    if missing:
        raise BagError(f'{contents.path}: no messages on {", ".join(missing)} (name the '
                       'topics with --command-topic and --feedback-topic)')
    plans = [_plan(message) for _, message in contents.topics[command_topic]]
    plans = sorted((p for p in plans if p is not None), key=lambda p: p.stamp_ns)
    if not plans:
        raise BagError(f'{contents.path}: no plan on {command_topic} has positions, '
                       'velocities and accelerations on every point')
    names = plans[0].names
    plans = [p for p in plans if p.names == names]
    feedback = contents.topics[feedback_topic]
    stamps = np.array([log_time if use_receive_time else time_nanoseconds(m.header.stamp)
                       for log_time, m in feedback], dtype=np.int64)
    if not use_receive_time and np.all(stamps == 0):
        raise BagError(f'{contents.path}: every {feedback_topic} header stamp is 0; '
                       'use --use-receive-time')
    sizes = {len(m.position) for _, m in feedback}
    if len(sizes) != 1:
        raise BagError(f'{contents.path}: {feedback_topic} messages have '
                       f'{sorted(sizes)} positions')
    try:
        matched = match_feedback(plans, names, stamps, list(feedback[0][1].name),
                                 np.array([m.position for _, m in feedback]))
    except ValueError as error:
        raise BagError(f'{contents.path}: {error}') from None
    recorded = _recorded_limits(contents.topics.get('/diagnostics', []))
    return Run(contents.path, names, matched.times, matched.commanded_positions,
               matched.commanded_velocities, matched.actual_positions, np.zeros((0,)),
               recorded or limits, contents.truncated, matched)


def _plan(message):
    """Return a recorded plan as a SampledTrajectory at its own point spacing, or None."""
    points = message.points
    if len(points) < 2:
        return None
    period_ns = (time_nanoseconds(points[1].time_from_start)
                 - time_nanoseconds(points[0].time_from_start))
    return sampled_trajectory(message, period_ns) if period_ns > 0 else None


def _recorded_limits(diagnostics):
    for _, message in reversed(diagnostics):
        for status in message.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name == 'jerk_planner: plan' and 'limits.velocity' in values:
                return Limits(*([float(v) for v in values[f'limits.{k}'].split(',')]
                                for k in ('velocity', 'acceleration', 'jerk')))
    return None


@dataclass(frozen=True)
class Analysis:
    run: Run
    report: TrackingReport

    def to_dict(self) -> dict:
        report = self.report
        data = {'bag': str(self.run.path), 'truncated': self.run.truncated,
                'joint_names': list(report.joint_names), 'samples': int(report.times.size),
                'duration_s': float(report.times[-1]),
                'error_max_m': report.error_max.tolist(),
                'error_mean_m': report.error_mean.tolist(),
                'error_rms_m': report.error_rms.tolist(),
                'peak_velocity': report.peaks[0].tolist(),
                'peak_acceleration': report.peaks[1].tolist(),
                'peak_jerk': report.peaks[2].tolist(),
                'jerk_integral': report.jerk_integral.tolist()}
        if report.ratios is not None:
            data['peak_ratios'] = {k: report.ratios[i].tolist()
                                   for i, k in enumerate(('velocity', 'acceleration', 'jerk'))}
        if self.run.feedback is not None:
            data['feedback'] = _feedback_summary(self.run)
        if report.pose is not None:
            pose = report.pose
            data['pose_error'] = {'rotation_max_deg': pose.rotation_max_deg.tolist(),
                                  'rotation_mean_deg': pose.rotation_mean_deg.tolist(),
                                  'translation_max_mm': pose.translation_max_mm.tolist(),
                                  'translation_mean_mm': pose.translation_mean_mm.tolist()}
        return data

    def rows(self):
        """One row per joint: error max/mean/RMS in mm, peaks (and ratios), jerk integral."""
        report = self.report
        rows = []
        for j, name in enumerate(report.joint_names):
            ratio = (lambda k: '' if report.ratios is None else f' ({report.ratios[k, j]:.3f})')
            rows.append([name, f'{report.error_max[j] * 1e3:.4f}',
                         f'{report.error_mean[j] * 1e3:.4f}', f'{report.error_rms[j] * 1e3:.4f}',
                         f'{report.peaks[0, j]:.4g}{ratio(0)}',
                         f'{report.peaks[1, j]:.4g}{ratio(1)}',
                         f'{report.peaks[2, j]:.4g}{ratio(2)}',
                         f'{report.jerk_integral[j]:.4g}'])
        return rows

    def text(self) -> str:
        report = self.report
        lines = [f'{self.run.path}: {report.times.size} samples, {report.times[-1]:.3f} s'
                 + (' (TRUNCATED: writer did not finish)' if self.run.truncated else '')]
        if self.run.feedback is not None:
            summary = _feedback_summary(self.run)
            gaps = ', '.join(f'{g["length_s"] * 1e3:.1f} ms at {g["start_s"]:.3f} s'
                             for g in summary['gaps']) or 'none'
            lines.append(f'feedback: {summary["samples_used"]} of {summary["samples_total"]} '
                         f'samples used (after the first plan starts), at '
                         f'{summary["rate_hz"]:.1f} Hz; gaps over {GAP_PERIODS} periods: '
                         f'{gaps}' + ('' if self.run.limits is not None else
                                      '; no limits (record /diagnostics or give '
                                      '--params-file)'))
        lines.append(table(['joint', 'err max [mm]', 'err mean [mm]', 'err RMS [mm]',
                            'peak |v| m/s', 'peak |a| m/s²', 'peak |j| m/s³',
                            '∫j² [m²/s⁵]'], self.rows()))
        if report.pose is not None:
            pose = report.pose
            lines.append(table(
                ['pose error', 'roll', 'pitch', 'yaw', 'x', 'y', 'z'],
                [['max'] + [f'{v:.4f} deg' for v in pose.rotation_max_deg]
                 + [f'{v:.4f} mm' for v in pose.translation_max_mm],
                 ['mean'] + [f'{v:.4f} deg' for v in pose.rotation_mean_deg]
                 + [f'{v:.4f} mm' for v in pose.translation_mean_mm]]))
        return '\n'.join(lines)


def is_servo_bag(path) -> bool:
    """Whether a bag holds the mock servo's own log (else: a platform's command + feedback)."""
    return bool(read_messages(path, (COMMANDED,)).topics.get(COMMANDED))


def analyze_bag(path, geometry=None, feedback=None) -> Analysis:
    """
    Load a bag and compute its :class:`TrackingReport`.

    A mock servo bag unless ``feedback`` is given: then a platform's bag, read by
    :func:`load_feedback_run` with those keyword arguments.
    """
    run = load_run(path) if feedback is None else load_feedback_run(path, **feedback)
    if run.truncated:
        print(f'warning: {run.path} ends early (its writer was killed?); analysing the '
              f'{run.times.size} samples up to the last complete chunk', file=sys.stderr)
    use_geometry = geometry if len(run.joint_names) == 6 else None
    command = None if run.feedback is None else (run.feedback.command_times,
                                                 run.feedback.command_velocities)
    return Analysis(run, tracking_report(run.joint_names, run.times, run.commanded_positions,
                                         run.commanded_velocities, run.actual_positions,
                                         run.limits, use_geometry, command))


def comparison_text(first: Analysis, second: Analysis) -> str:
    """Tabulate the key numbers of two runs side by side, with second / first ratios."""
    def numbers(analysis):
        report = analysis.report
        values = {'max tracking error [mm]': report.error_max.max() * 1e3,
                  'mean tracking error [mm]': report.error_mean.mean() * 1e3,
                  'peak |jerk| [m/s³]': report.peaks[2].max(),
                  '∫ jerk² (sum) [m²/s⁵]': report.jerk_integral.sum()}
        if report.pose is not None:
            values['max roll error [deg]'] = report.pose.rotation_max_deg[0]
            values['mean roll error [deg]'] = report.pose.rotation_mean_deg[0]
        return values
    a, b = numbers(first), numbers(second)
    rows = [[key, f'{a[key]:.5g}', f'{b[key]:.5g}',
             f'{b[key] / a[key]:.3f}' if a[key] else '-'] for key in a if key in b]
    return table(['quantity', str(first.run.path.parent.name or first.run.path.name),
                  str(second.run.path.parent.name or second.run.path.name), 'second / first'],
                 rows)


def dump_json(analyses) -> str:
    if len(analyses) == 1:
        return json.dumps(analyses[0].to_dict())
    return json.dumps({'first': analyses[0].to_dict(), 'second': analyses[1].to_dict()})

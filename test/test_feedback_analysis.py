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
A real platform's bag: the planner's plans and a drive's JointState, by another writer.

The bag is written with rosbags' MCAP writer (not this package's): two plans, the second
taking over mid-way, and feedback at 500 Hz with 0.3 ms of jitter, two dropped runs of
20 ms, an extra joint, another joint order and a known tracking error per joint, so the
analysis must give that error, the feedback rate, the gaps and the command's own peaks.
"""
import json
import re

from jerk_planner.bags.bag import BagError
from jerk_planner.bags.bag_analysis import analyze_bag
from jerk_planner.cli import main
from jerk_planner.config_files import config_path
from jerk_planner.core.planner_settings import PlannerSettings
from jerk_planner.core.poses import load_platform, ros_parameters
from jerk_planner.core.problem_file import read_yaml
from jerk_planner.core.request import MotionState, plan_request
from jerk_planner.core.stewart import strokes
import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

PARAMS = config_path('stewart_platform.yaml')
START = 1_797_000_000_000_000_000
TAKEOVER = 0.3
#: The drive lags its command by these, m, one per leg.
ERRORS = np.arange(1, 7) * 1e-4
GAPS = ((0.2, 0.02), (0.55, 0.02))
STORE = get_typestore(Stores.ROS2_JAZZY)
TYPES = STORE.types


def _plans():
    """Two plans of the node's settings: the second takes over 0.3 s into the first."""
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(PARAMS)))
    geometry = load_platform(PARAMS)
    home = strokes(geometry, geometry.home_position, np.array([0, 0, 0, 1.0]))[0]
    first = plan_request(settings, np.array([home, home + 0.004]), 0.6)
    start = MotionState.of_plan(first, TAKEOVER)
    second = plan_request(settings, np.array([home + 0.001]), 0.5, start=start)
    assert first.feasible and second.feasible
    return settings, [(START, first), (START + int(TAKEOVER * 1e9), second)]


def _stamp(ns):
    return TYPES['builtin_interfaces/msg/Time'](int(ns // 10**9), int(ns % 10**9))


def _trajectory(names, stamp_ns, plan):
    samples = plan.samples
    point = TYPES['trajectory_msgs/msg/JointTrajectoryPoint']
    duration = TYPES['builtin_interfaces/msg/Duration']
    points = [point(samples.positions[k], samples.velocities[k], samples.accelerations[k],
                    np.zeros(0), duration(int(k // 1000), int(k % 1000) * 1_000_000))
              for k in range(samples.times.size)]
    header = TYPES['std_msgs/msg/Header'](_stamp(stamp_ns), 'base_link')
    return TYPES['trajectory_msgs/msg/JointTrajectory'](header, list(names), points)


def _command(plans, t):
    """Return the command in force t s after the first plan's start (independently)."""
    stamp, plan = [p for p in plans if p[0] <= START + t * 1e9][-1]
    local = t - (stamp - START) * 1e-9
    return plan.spline.ppoly()(min(local, plan.execution_time))


def _write_bag(path, stamped=True):
    settings, plans = _plans()
    names = list(settings.joint_names)
    rng = np.random.default_rng(0)
    times = np.arange(0.0, 1.0, 0.002) + rng.uniform(-0.3e-3, 0.3e-3, 500)
    dropped = np.zeros(times.size, dtype=bool)
    for start, length in GAPS:
        dropped |= (times >= start) & (times < start + length)
    times = times[~dropped]
    order = [5, 'gripper', 0, 3, 1, 4, 2]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        command = writer.add_connection('/jerk_planner/joint_trajectory',
                                        'trajectory_msgs/msg/JointTrajectory', typestore=STORE)
        feedback = writer.add_connection('/joint_states', 'sensor_msgs/msg/JointState',
                                         typestore=STORE)
        messages = [(stamp - 5_000_000, command, _trajectory(names, stamp, plan),
                     'trajectory_msgs/msg/JointTrajectory') for stamp, plan in plans]
        for t in times:
            actual = _command(plans, max(t, 0.0)) - ERRORS
            positions = [0.5 if j == 'gripper' else actual[j] for j in order]
            ns = START + int(round(t * 1e9))
            header = TYPES['std_msgs/msg/Header'](_stamp(ns if stamped else 0), '')
            state = TYPES['sensor_msgs/msg/JointState'](
                header, ['gripper' if j == 'gripper' else names[j] for j in order],
                np.array(positions), np.zeros(7), np.zeros(0))
            messages.append((ns + 2_000_000, feedback, state, 'sensor_msgs/msg/JointState'))
        for log_time, connection, message, typename in sorted(messages, key=lambda m: m[0]):
            writer.write(connection, log_time, STORE.serialize_cdr(message, typename))
    return settings, plans, times


def test_a_platform_bag_gives_the_known_tracking_error_rate_and_gaps(tmp_path):
    settings, plans, times = _write_bag(tmp_path / 'platform')
    analysis = analyze_bag(tmp_path / 'platform', load_platform(PARAMS), feedback={
        'limits': settings.limits})
    report, feedback = analysis.report, analysis.run.feedback
    assert report.joint_names == settings.joint_names
    np.testing.assert_allclose(report.error_max, ERRORS, atol=1e-9)
    np.testing.assert_allclose(report.error_mean, ERRORS, atol=1e-9)
    assert feedback.times.size == np.sum(times >= 0) and feedback.samples_total == times.size
    assert 1 / feedback.feedback_period == pytest.approx(500, rel=0.01)
    assert len(feedback.gaps) == 2
    for (start, length), (gap_start, gap_length) in zip(GAPS, feedback.gaps):
        assert gap_start == pytest.approx(start, abs=2.5e-3)
        # From the last sample before the dropped run to the first after it: 19.7-22.6 ms.
        assert gap_length == pytest.approx(length + 0.0011, abs=1.6e-3)
    executed = np.vstack([plans[0][1].samples.velocities[:int(TAKEOVER * 1000)],
                          plans[1][1].samples.velocities])
    np.testing.assert_allclose(report.peaks[0], np.abs(executed).max(axis=0), rtol=1e-12)
    assert np.all(report.ratios <= 1 + 1e-6)
    assert report.pose.rotation_max_deg.max() > 0


def test_the_cli_reads_a_platform_bag_and_says_what_it_used(tmp_path, capsys):
    _write_bag(tmp_path / 'platform')
    plot = tmp_path / 'platform.png'
    assert main(['analyze', str(tmp_path / 'platform'), '--params-file', str(PARAMS),
                 '--plot', str(plot)]) == 0
    assert plot.stat().st_size > 10_000
    out = capsys.readouterr().out
    assert re.search(r'feedback: \d+ of \d+ samples used .* at 50\d\.\d Hz; gaps over 3 '
                     r'periods: 2\d\.\d ms at 0\.\d+ s, 2\d\.\d ms at 0\.\d+ s', out), out
    assert main(['analyze', str(tmp_path / 'platform'), '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data['feedback']['gaps']) == 2 and 'peak_ratios' not in data
    np.testing.assert_allclose(data['error_max_m'], ERRORS, atol=1e-9)


def test_feedback_without_stamps_needs_the_receive_time(tmp_path, capsys):
    _write_bag(tmp_path / 'unstamped', stamped=False)
    with pytest.raises(BagError, match='header stamp is 0; use --use-receive-time'):
        analyze_bag(tmp_path / 'unstamped', feedback={})
    analysis = analyze_bag(tmp_path / 'unstamped', feedback={'use_receive_time': True})
    # Received 2 ms after it was measured: the error now includes 2 ms of the motion.
    assert analysis.run.feedback.times.size > 0
    assert np.all(analysis.report.error_max > ERRORS - 1e-9)
    assert main(['analyze', str(tmp_path / 'unstamped'), '--feedback-topic', '/nothing']) == 2
    assert 'no messages on /nothing' in capsys.readouterr().err

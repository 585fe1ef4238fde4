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

"""Bag analysis on synthetic bags with known answers, and the paper's experiment."""

import json
import shutil

from jerk_planner.bags.bag import BagError, read_messages
from jerk_planner.bags.bag_analysis import analyze_bag, comparison_text
from jerk_planner.bags.servo_log import open_servo_bag, write_limits, write_step
from jerk_planner.cli import main
from jerk_planner.config_files import config_path
from jerk_planner.core.poses import load_platform
from jerk_planner.core.problem import Limits
from jerk_planner.core.servo_model import ServoStep
from jerk_planner.core.stewart import strokes
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

NAMES = [f'leg_{i}' for i in range(1, 7)]
PERIOD_NS = 1_000_000
START = 1_800_000_000 * 10**9
LIMITS = Limits([0.5] * 6, [5.0] * 6, [50.0] * 6)


@pytest.fixture(scope='module')
def geometry():
    return load_platform(config_path('stewart_platform.yaml'))


def _write(directory, commanded, actual, velocities=None, flush_period=0.25):
    bag = open_servo_bag(directory, flush_period)
    write_limits(bag, START, LIMITS)
    velocities = np.zeros_like(commanded) if velocities is None else velocities
    for k in range(commanded.shape[0]):
        step = ServoStep(actual[k], np.zeros(6), np.zeros(6), np.zeros(6))
        write_step(bag, START + k * PERIOD_NS, NAMES, (commanded[k], velocities[k], 0),
                   np.zeros(6), step)
    return bag


def _known_errors(count=1000):
    times = np.arange(count) * 1e-3
    commanded = 0.01 * np.sin(np.pi * times)[:, None] * np.arange(1, 7)
    errors = np.tile(1e-4 * np.arange(1, 7), (count, 1))
    errors[500] *= -3
    return times, commanded, commanded - errors, errors


def test_tracking_numbers_are_exact(tmp_path):
    times, commanded, actual, errors = _known_errors()
    velocities = 0.01 * np.pi * np.cos(np.pi * times)[:, None] * np.arange(1, 7)
    _write(tmp_path / 'bag', commanded, actual, velocities).close()
    report = analyze_bag(tmp_path / 'bag').report
    np.testing.assert_allclose(report.error_max, 3e-4 * np.arange(1, 7), rtol=1e-12)
    np.testing.assert_allclose(report.error_mean, 1e-4 * np.arange(1, 7) * (999 + 3) / 1000,
                               rtol=1e-12)
    np.testing.assert_allclose(report.error_rms, 1e-4 * np.arange(1, 7) * np.sqrt(
        (999 + 9) / 1000), rtol=1e-12)
    np.testing.assert_allclose(report.peaks[0], 0.01 * np.pi * np.arange(1, 7), rtol=1e-12)
    np.testing.assert_allclose(report.ratios[0], report.peaks[0] / 0.5)
    np.testing.assert_allclose(report.peaks[1], 0.01 * np.pi**2 * np.arange(1, 7), rtol=2e-3)
    np.testing.assert_allclose(report.times, times, atol=1e-12)


def test_known_roll_offset_is_the_roll_error(tmp_path, geometry):
    rolls = np.radians(np.linspace(-5, 5, 200))
    offset = 0.5
    home = np.tile(geometry.home_position, (rolls.size, 1))
    commanded = strokes(geometry, home, Rotation.from_euler('x', rolls[:, None]).as_quat())
    actual = strokes(geometry, home, Rotation.from_euler(
        'x', rolls[:, None] - np.radians(offset)).as_quat())
    _write(tmp_path / 'bag', commanded, actual).close()
    pose = analyze_bag(tmp_path / 'bag', geometry).report.pose
    assert pose.rotation_max_deg[0] == pytest.approx(offset, abs=1e-9)
    assert pose.rotation_mean_deg[0] == pytest.approx(offset, abs=1e-9)
    np.testing.assert_allclose(pose.rotation_max_deg[1:], 0, atol=1e-9)
    np.testing.assert_allclose(pose.translation_max_mm, 0, atol=1e-6)


def test_compare_gives_ratios_and_the_plot_is_written(tmp_path, capsys):
    _, commanded, actual, errors = _known_errors()
    _write(tmp_path / 'one', commanded, actual).close()
    _write(tmp_path / 'two', commanded, commanded - 2 * errors).close()
    one, two = analyze_bag(tmp_path / 'one'), analyze_bag(tmp_path / 'two')
    text = comparison_text(one, two)
    line = next(row for row in text.splitlines() if row.startswith('max tracking error'))
    assert line.split()[-1] == '2.000'
    png = tmp_path / 'compare.png'
    assert main(['analyze', str(tmp_path / 'one'), '--compare', str(tmp_path / 'two'),
                 '--plot', str(png), '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert data['second']['error_max_m'][5] == pytest.approx(2 * data['first']['error_max_m'][5])
    assert png.stat().st_size > 20_000


def test_truncated_bag_is_read_to_its_last_flushed_chunk(tmp_path, capsys):
    _, commanded, actual, _ = _known_errors(3000)
    bag = _write(tmp_path / 'bag', commanded, actual, flush_period=0.25)
    bag.flush()
    file = bag.path
    size = file.stat().st_size
    cut = tmp_path / 'cut'
    cut.mkdir()
    shutil.copyfile(file, cut / 'cut_0.mcap')
    with open(cut / 'cut_0.mcap', 'r+b') as handle:
        handle.truncate(int(size * 0.7))
    bag.close()
    contents = read_messages(cut)
    assert contents.truncated
    flushed = len(contents.topics['/mock_servo/commanded'])
    assert 1000 <= flushed < 3000 and flushed % 250 == 0
    assert len(contents.topics['/mock_servo/actual']) == flushed
    analysis = analyze_bag(cut)
    assert analysis.run.truncated and analysis.report.times.size == flushed
    assert 'ends early' in capsys.readouterr().err
    assert main(['analyze', str(cut), '--json']) == 0
    assert json.loads(capsys.readouterr().out)['truncated'] is True


def test_bag_without_servo_topics_is_a_clear_error(tmp_path, capsys):
    bag = open_servo_bag(tmp_path / 'empty')
    write_limits(bag, START, LIMITS)
    bag.close()
    with pytest.raises(BagError, match=r'no messages on /mock_servo/commanded, '
                                       r'/mock_servo/actual'):
        analyze_bag(tmp_path / 'empty')
    assert main(['analyze', str(tmp_path / 'empty')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('jerk-planner analyze: error: ') and err.count('\n') == 1
    (tmp_path / 'junk.mcap').write_bytes(b'not an mcap file at all')
    assert main(['analyze', str(tmp_path / 'junk.mcap')]) == 2
    assert 'not a readable MCAP file' in capsys.readouterr().err


def test_paper_experiment(tmp_path):
    from jerk_planner.experiment import run
    summary = run(tmp_path)
    cubic = summary['cubic_spline']
    assert cubic['peak_jerk_ratio'] > 10
    for name in ('free_optimum', 'm_part', 'anchored_0ms', 'anchored_2ms', 'anchored_5ms',
                 'streaming_3', 'streaming_8'):
        optimal = summary[name]
        assert optimal['peak_jerk_ratio'] <= 1.0 + 1e-9, name
        assert optimal['jerk_integral'] < cubic['jerk_integral'] / 10, name
        assert optimal['roll_error_max_deg'] < cubic['roll_error_max_deg'], name
    assert summary['free_optimum']['max_knot_shift_ms'] > 100
    anchored = summary['anchored_0ms']
    assert anchored['reference_roll_error_middle_max_deg'] < 0.1
    assert summary['free_optimum']['reference_roll_error_middle_max_deg'] > 1
    for name, delay in (('streaming_3', 0.06), ('streaming_8', 0.16)):
        streaming = summary[name]
        assert streaming['delay_s'] == pytest.approx(delay)
        assert streaming['stalls'] == 0 and streaming['dropped'] == 0
    # With 8 cycles the stream follows the reference delayed by its lag within 0.5 deg
    # and 0.05 deg on average; with 3 the start's velocity step costs more.
    assert summary['streaming_8']['delayed_reference_roll_error_max_deg'] < 0.5
    assert summary['streaming_8']['delayed_reference_roll_error_mean_deg'] < 0.05
    assert summary['streaming_3']['delayed_reference_roll_error_mean_deg'] < 0.5
    assert (tmp_path / 'experiment.png').stat().st_size > 20_000
    assert json.loads((tmp_path / 'summary.json').read_text())['actuator']['resonance_hz'] > 20


def test_replay_reproduces_the_original_plans(tmp_path, geometry):
    from jerk_planner.bags.bag import TYPESTORE
    from jerk_planner.bags.replay import replay
    from jerk_planner.bags.servo_log import write_trajectory
    from jerk_planner.core.planner_settings import PlannerSettings
    from jerk_planner.core.poses import ros_parameters, roll_trajectory
    from jerk_planner.core.problem_file import read_yaml
    from jerk_planner.core.request import MotionState, plan_request
    from jerk_planner.core.stewart import check_reachable
    params = config_path('stewart_platform.yaml')
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(params)))
    _, positions, quaternions = roll_trajectory(geometry, duration=1.0)
    types = TYPESTORE.types
    header = types['std_msgs/msg/Header'](types['builtin_interfaces/msg/Time'](0, 0),
                                          'base_link')
    poses = [types['geometry_msgs/msg/Pose'](types['geometry_msgs/msg/Point'](*p),
                                             types['geometry_msgs/msg/Quaternion'](*q))
             for p, q in zip(positions, quaternions)]
    joints = np.array([[0.001] * 6, [0.0] * 6])
    duration = types['builtin_interfaces/msg/Duration']
    point = types['trajectory_msgs/msg/JointTrajectoryPoint']
    joint_request = types['trajectory_msgs/msg/JointTrajectory'](header, NAMES, [
        point(row, np.zeros(0), np.zeros(0), np.zeros(0), duration(0, 0)) for row in joints])
    original = open_servo_bag(tmp_path / 'original')
    original.write('/jerk_planner/waypoints',
                   types['geometry_msgs/msg/PoseArray'](header, poses), START)
    original.write('/jerk_planner/joint_waypoints', joint_request, START + 10**9)
    first = plan_request(settings, check_reachable(geometry, positions, quaternions),
                         cycle=settings.instruction_cycle)
    second = plan_request(settings, joints, start=MotionState.of_plan(first, float('inf')))
    for k, result in enumerate((first, second)):
        write_trajectory(original, START + k * 10**9, NAMES, 'base_link', result.samples)
    original.close()
    replay(tmp_path / 'original', params, tmp_path / 'replayed')
    recorded = read_messages(tmp_path / 'original').topics['/jerk_planner/joint_trajectory']
    replayed = read_messages(tmp_path / 'replayed').topics['/jerk_planner/joint_trajectory']
    assert len(recorded) == len(replayed) == 2
    for (_, a), (_, b) in zip(recorded, replayed):
        assert len(a.points) == len(b.points)
        np.testing.assert_array_equal([p.positions for p in a.points],
                                      [p.positions for p in b.points])
    run = analyze_bag(tmp_path / 'replayed', geometry).run
    assert run.times.size == len(recorded[0][1].points) + len(recorded[1][1].points) - 1


def test_large_bags_report_progress(tmp_path, capsys, monkeypatch):
    import jerk_planner.bags.bag as bag_module
    _, commanded, actual, _ = _known_errors(3000)
    _write(tmp_path / 'bag', commanded, actual).close()
    monkeypatch.setattr(bag_module, 'PROGRESS_BYTES', 1000)
    analyze_bag(tmp_path / 'bag')
    lines = [line for line in capsys.readouterr().err.splitlines() if line.endswith('%')]
    assert lines and lines[-1].endswith('0 %') and len(lines) <= 10


def test_a_bag_of_an_earlier_run_is_replaced_and_nothing_else_is_removed(tmp_path):
    from jerk_planner.bags.bag import remove_bag
    bag = open_servo_bag(tmp_path / 'run')
    write_limits(bag, START, LIMITS)
    bag.close()
    assert remove_bag(tmp_path / 'run') and not (tmp_path / 'run').exists()
    assert not remove_bag(tmp_path / 'run')
    open_servo_bag(tmp_path / 'run').close()
    (tmp_path / 'notes').mkdir()
    (tmp_path / 'notes' / 'mine.txt').write_text('keep')
    with pytest.raises(BagError, match='exists and is not a bag of an earlier run'):
        remove_bag(tmp_path / 'notes')
    assert (tmp_path / 'notes' / 'mine.txt').read_text() == 'keep'

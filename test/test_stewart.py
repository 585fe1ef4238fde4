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

"""Stewart platform kinematics: IK/FK round trip, Jacobian, reachability, pose files."""

import dataclasses

from jerk_planner.cli import main
from jerk_planner.config_files import config_path
from jerk_planner.core.planner import plan
from jerk_planner.core.poses import (load_platform, load_pose_problem, normalise_quaternions,
                                     platform_from_parameters, pose_problem, roll_trajectory)
from jerk_planner.core.problem import ProblemError
from jerk_planner.core.stewart import (check_reachable, condition_numbers, forward_kinematics,
                                       inverse_jacobian, KinematicsError, leg_lengths, strokes)
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
import yaml


@pytest.fixture(scope='module')
def geometry():
    return load_platform(config_path('stewart_platform.yaml'))


def _random_poses(geometry, count, seed=0):
    rng = np.random.default_rng(seed)
    positions = geometry.home_position + rng.uniform(-0.04, 0.04, (count, 3))
    quaternions = Rotation.from_rotvec(rng.uniform(-0.15, 0.15, (count, 3))).as_quat()
    return positions, quaternions


def test_home_strokes_are_zero_and_legs_equal(geometry):
    home = strokes(geometry, geometry.home_position, [0, 0, 0, 1])
    np.testing.assert_allclose(home, 0.0, atol=1e-15)
    lengths = geometry.home_leg_lengths
    np.testing.assert_allclose(lengths, lengths[0], rtol=1e-14)
    assert lengths[0] == pytest.approx(np.sqrt(0.45**2 + np.sum(
        (geometry.platform_anchors[0] - geometry.base_anchors[0])[:2]**2)))


def test_symmetric_layout_gives_symmetric_leg_lengths(geometry):
    """A 120 deg turn of the pose about z permutes the legs by two; yaw keeps pairs equal."""
    positions, quaternions = _random_poses(geometry, 20)
    turn = Rotation.from_euler('z', 120, degrees=True)
    turned_positions = turn.apply(positions)
    turned_quaternions = (turn * Rotation.from_quat(quaternions) * turn.inv()).as_quat()
    np.testing.assert_allclose(leg_lengths(geometry, turned_positions, turned_quaternions),
                               np.roll(leg_lengths(geometry, positions, quaternions), 2, axis=1),
                               atol=1e-12)
    yawed = leg_lengths(geometry, geometry.home_position,
                        Rotation.from_euler('z', 5, degrees=True).as_quat())[0]
    np.testing.assert_allclose(yawed[0::2], yawed[0], rtol=1e-12)
    np.testing.assert_allclose(yawed[1::2], yawed[1], rtol=1e-12)
    assert abs(yawed[0] - yawed[1]) > 1e-3


def test_explicit_anchors_equal_the_symmetric_form(geometry):
    parameters = {'platform.base_anchors': geometry.base_anchors.ravel().tolist(),
                  'platform.platform_anchors': geometry.platform_anchors.ravel().tolist(),
                  'platform.home_position': geometry.home_position.tolist(),
                  'platform.stroke_min': -0.1, 'platform.stroke_max': 0.1}
    explicit = platform_from_parameters(parameters)
    positions, quaternions = _random_poses(geometry, 5)
    np.testing.assert_allclose(leg_lengths(explicit, positions, quaternions),
                               leg_lengths(geometry, positions, quaternions))


def test_ik_then_fk_round_trip_on_random_poses(geometry):
    positions, quaternions = _random_poses(geometry, 400)
    found_positions, found_quaternions = forward_kinematics(
        geometry, leg_lengths(geometry, positions, quaternions))
    np.testing.assert_allclose(found_positions, positions, atol=1e-9)
    angle = (Rotation.from_quat(found_quaternions).inv() * Rotation.from_quat(quaternions))
    assert np.max(angle.magnitude()) < 1e-9


def test_fk_from_a_given_initial_guess(geometry):
    positions, quaternions = _random_poses(geometry, 10, seed=4)
    found, _ = forward_kinematics(geometry, leg_lengths(geometry, positions, quaternions),
                                  positions + 1e-3, quaternions)
    np.testing.assert_allclose(found, positions, atol=1e-9)


def test_fk_failure_to_converge_is_an_error(geometry):
    impossible = np.full((1, 6), 5.0)
    with pytest.raises(KinematicsError, match=r'sample 0 did not converge in 3 iterations'):
        forward_kinematics(geometry, impossible, max_iterations=3)


def test_inverse_jacobian_matches_finite_differences(geometry):
    positions, quaternions = _random_poses(geometry, 3, seed=2)
    jacobian = inverse_jacobian(geometry, positions, quaternions)
    step = 1e-7
    for k in range(3):
        numeric = np.zeros((6, 6))
        for i in range(6):
            delta = np.zeros(6)
            delta[i] = step
            rotations = [(Rotation.from_rotvec(s * delta[3:]) * Rotation.from_quat(
                quaternions[k])).as_quat() for s in (1, -1)]
            up = leg_lengths(geometry, positions[k] + delta[:3], rotations[0])
            down = leg_lengths(geometry, positions[k] - delta[:3], rotations[1])
            numeric[:, i] = (up - down)[0] / (2 * step)
        np.testing.assert_allclose(jacobian[k], numeric, atol=1e-8)


def test_unreachable_pose_names_waypoint_leg_and_limit(geometry):
    positions = np.array([geometry.home_position, geometry.home_position + [0, 0, 0.15]])
    quaternions = np.tile([0, 0, 0, 1.0], (2, 1))
    with pytest.raises(KinematicsError,
                       match=r'poses\[1\]: leg_1 stroke 0.1\d+ m is beyond stroke_max 0.1 m'):
        check_reachable(geometry, positions, quaternions)
    low = np.array([geometry.home_position - [0, 0, 0.2]])
    with pytest.raises(KinematicsError, match=r'poses\[0\]: leg_1 .* beyond stroke_min -0.1 m'):
        check_reachable(geometry, low, quaternions[:1])


def test_near_singular_pose_is_rejected(geometry):
    """With the platform in the base plane every leg is horizontal: heave is lost."""
    wide = dataclasses.replace(geometry, stroke_min=-0.5, stroke_max=0.5)
    flat = np.array([[0.0, 0.0, 1e-6]])
    assert condition_numbers(wide, flat, [0, 0, 0, 1])[0] > 1e4
    with pytest.raises(KinematicsError, match=r'poses\[0\]: near-singular pose, inverse '
                                              r'Jacobian condition number .* exceeds'):
        check_reachable(wide, flat, [[0, 0, 0, 1]])


def test_paper_roll_experiment_is_reachable(geometry):
    times, positions, quaternions = roll_trajectory(geometry)
    assert times.size == 201 and times[-1] == pytest.approx(4.0)
    roll = Rotation.from_quat(quaternions).as_euler('xyz', degrees=True)[:, 0]
    np.testing.assert_allclose(roll, 10 * np.sin(np.pi * times), atol=1e-9)
    stroke = check_reachable(geometry, positions, quaternions)
    assert 0.03 < np.abs(stroke).max() < geometry.stroke_max
    assert condition_numbers(geometry, positions, quaternions).max() < 3


def test_quaternions_normalised_within_tolerance_rejected_beyond():
    np.testing.assert_allclose(normalise_quaternions([[0, 0, 0, 1.0005]]), [[0, 0, 0, 1]])
    with pytest.raises(KinematicsError, match=r'pose 1: quaternion .* has norm 0.5'):
        normalise_quaternions([[0, 0, 0, 1], [0, 0, 0, 0.5]])
    with pytest.raises(KinematicsError, match=r'pose 0: .* has norm 0'):
        normalise_quaternions([[0, 0, 0, 0]])


def test_cartesian_plan_meets_limits_and_passes_through_poses(geometry):
    problem = load_pose_problem(config_path('example_poses.yaml'), geometry)
    result = plan(problem)
    assert result.feasible
    assert problem.joint_names == tuple(f'leg_{i}' for i in range(1, 7))
    poly = result.spline.ppoly()
    real_times = result.spline.times[np.r_[0, 2:problem.knot_count - 2, -1]]
    data = yaml.safe_load(config_path('example_poses.yaml').read_text())
    first = data['poses'][1]
    quaternion = Rotation.from_euler('xyz', first['rpy_deg'], degrees=True).as_quat()
    expected = strokes(geometry, first['position'], quaternion)[0]
    np.testing.assert_allclose(poly(real_times[1]), expected, atol=1e-12)
    positions, quaternions = forward_kinematics(
        geometry, poly(real_times) + geometry.home_leg_lengths)
    np.testing.assert_allclose(positions[1], first['position'], atol=1e-9)


def test_pose_problem_rejects_unreachable_poses(geometry):
    positions = np.array([geometry.home_position, geometry.home_position + [0.3, 0, 0]])
    with pytest.raises(KinematicsError, match=r'poses\[1\]: leg_\d'):
        pose_problem(geometry, positions, np.tile([0, 0, 0, 1.0], (2, 1)),
                     {'limits': {'velocity': [1] * 6, 'acceleration': [1] * 6,
                                 'jerk': [1] * 6}, 'execution_time': 2.0})


@pytest.mark.parametrize('change, message', [
    ({'platform.colour': 1}, r'platform.colour: unknown key'),
    ({'platform.stroke_max': None}, r'platform.stroke_max: missing'),
    ({'platform.base_radius': 'wide'}, r"platform.base_radius: expected a number, got 'wide'"),
    ({'platform.stroke_min': 0.1}, r'need stroke_min < 0 < stroke_max'),
    ({'platform.base_anchors': [0.0] * 17}, r'platform.base_anchors: expected 18 finite'),
])
def test_bad_platform_parameters(change, message):
    parameters = {'platform.base_radius': 0.35, 'platform.platform_radius': 0.25,
                  'platform.base_pair_separation': 0.26, 'platform.platform_pair_separation': 0.26,
                  'platform.home_height': 0.45, 'platform.stroke_min': -0.1,
                  'platform.stroke_max': 0.1}
    if 'platform.base_anchors' in change:
        parameters.update({'platform.platform_anchors': [0.0] * 18,
                           'platform.home_position': [0, 0, 0.4]})
    for key, value in change.items():
        if value is None:
            parameters.pop(key)
        else:
            parameters[key] = value
    with pytest.raises(ProblemError, match=message):
        platform_from_parameters(parameters)


def test_plan_poses_command(tmp_path, capsys):
    args = ['plan-poses', str(config_path('example_poses.yaml')), '--platform',
            str(config_path('stewart_platform.yaml')), '--json']
    assert main(args) == 0
    assert '"feasible": true' in capsys.readouterr().out
    bad = tmp_path / 'poses.yaml'
    bad.write_text(yaml.safe_dump({'poses': [{'position': [0, 0, 0.45],
                                              'quaternion': [0, 0, 0, 3]}],
                                   'limits': {'velocity': [1] * 6, 'acceleration': [1] * 6,
                                              'jerk': [1] * 6}}))
    assert main(['plan-poses', str(bad), '--platform',
                 str(config_path('stewart_platform.yaml'))]) == 2
    assert 'pose 0: quaternion [0.0, 0.0, 0.0, 3.0] has norm 3' in capsys.readouterr().err

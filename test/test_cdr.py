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

"""The numpy CDR encoder and decoder of JointTrajectory against independent serializers."""

from jerk_planner.bags.bag import TYPESTORE
from jerk_planner.codec.cdr import decode_joint_trajectory, encode_joint_trajectory
from jerk_planner.codec.trajectory_messages import sampled_trajectory
from jerk_planner.ros.messages import sampled_trajectory_from_cdr
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory

TYPES = TYPESTORE.types


def _reference(names, frame, stamp_ns, offsets, q, v, a, effort=None):
    point = TYPES['trajectory_msgs/msg/JointTrajectoryPoint']
    duration = TYPES['builtin_interfaces/msg/Duration']
    header = TYPES['std_msgs/msg/Header'](
        TYPES['builtin_interfaces/msg/Time'](stamp_ns // 10**9, stamp_ns % 10**9), frame)
    effort = np.zeros((len(offsets), 0)) if effort is None else effort
    message = TYPES['trajectory_msgs/msg/JointTrajectory'](header, names, [
        point(q[i], v[i], a[i], effort[i], duration(int(t // 10**9), int(t % 10**9)))
        for i, t in enumerate(offsets)])
    return bytes(TYPESTORE.serialize_cdr(message, 'trajectory_msgs/msg/JointTrajectory'))


@pytest.mark.parametrize('points, joints, frame', [(1, 1, ''), (3, 6, 'base_link'),
                                                   (5, 2, 'x'), (4, 3, 'odd_fr'),
                                                   (17, 7, 'world'), (4001, 6, 'base_link')])
def test_bytes_equal_rosbags_and_decode_with_rclpy(points, joints, frame):
    rng = np.random.default_rng(points * 10 + joints)
    q, v, a = rng.normal(size=(3, points, joints))
    offsets = np.arange(points, dtype=np.int64) * 1_000_000 + 1_999_999_999
    names = [f'j{i}' * (i + 1) for i in range(joints)]
    stamp = 1_797_190_000_123_456_789
    data = encode_joint_trajectory(names, frame, stamp, offsets, q, v, a)
    assert data == _reference(names, frame, stamp, offsets, q, v, a)
    message = deserialize_message(data, JointTrajectory)
    assert list(message.joint_names) == names and message.header.frame_id == frame
    np.testing.assert_array_equal([p.accelerations for p in message.points], a)
    assert message.points[-1].time_from_start.sec == offsets[-1] // 10**9


def test_a_trajectory_without_points_equals_rosbags():
    data = encode_joint_trajectory(['a', 'bb'], 'base_link', 5, np.zeros(0, dtype=np.int64),
                                   *np.zeros((3, 0, 2)))
    assert data == _reference(['a', 'bb'], 'base_link', 5, np.zeros(0, dtype=np.int64),
                              *np.zeros((3, 0, 2)))
    assert len(deserialize_message(data, JointTrajectory).points) == 0


@pytest.mark.parametrize('points, joints, frame', [(1, 1, ''), (2, 6, 'base_link'),
                                                   (5, 2, 'odd_fr'), (300, 6, 'base_link'),
                                                   (17, 7, 'world')])
def test_rosbags_bytes_decode_to_the_arrays_they_hold(points, joints, frame):
    """Point starts change parity mod 8 in some layouts (5 x 2: 0, 4, 4, ...): all covered."""
    rng = np.random.default_rng(points + joints)
    q, v, a = rng.normal(size=(3, points, joints))
    names = [f'joint_{i}' * (i % 3 + 1) for i in range(joints)]
    stamp = 1_797_190_000_123_456_789
    data = _reference(names, frame, stamp, np.arange(points) * 1_000_000, q, v, a)
    decoded = decode_joint_trajectory(data)
    assert decoded.names == tuple(names) and decoded.frame_id == frame
    assert decoded.stamp_ns == stamp
    for values, expected in zip((decoded.positions, decoded.velocities,
                                 decoded.accelerations), (q, v, a)):
        np.testing.assert_array_equal(values, expected)
    fast = sampled_trajectory_from_cdr(data, 1_000_000, names[::-1])
    slow = sampled_trajectory(deserialize_message(data, JointTrajectory), 1_000_000,
                              names[::-1])
    assert fast.names == slow.names and fast.stamp_ns == slow.stamp_ns
    np.testing.assert_array_equal(fast.accelerations, slow.accelerations)


def test_other_layouts_are_left_to_the_full_deserializer():
    """Efforts, missing accelerations, a big-endian or cut message: None, then rclpy."""
    q = np.ones((3, 2))
    names = ['a', 'b']
    with_effort = _reference(names, 'f', 5, np.arange(3), q, q, q, effort=q)
    assert decode_joint_trajectory(with_effort) is None
    assert sampled_trajectory_from_cdr(with_effort, 1_000_000).positions.shape == (3, 2)
    without_accelerations = _reference(names, 'f', 5, np.arange(3), q, q, np.zeros((3, 0)))
    assert decode_joint_trajectory(without_accelerations) is None
    assert sampled_trajectory_from_cdr(without_accelerations, 1_000_000) is None
    good = _reference(names, 'f', 5, np.arange(3), q, q, q)
    assert decode_joint_trajectory(b'\x00\x00' + good[2:]) is None
    assert decode_joint_trajectory(good[:-20]) is None
    assert sampled_trajectory_from_cdr(good, 1_000_000, ['a', 'missing']) is None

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

"""The numpy CDR encoder of JointTrajectory against two independent serializers."""

from jerk_planner.bag import TYPESTORE
from jerk_planner.cdr import encode_joint_trajectory
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory

TYPES = TYPESTORE.types


def _reference(names, frame, stamp_ns, offsets, q, v, a):
    point = TYPES['trajectory_msgs/msg/JointTrajectoryPoint']
    duration = TYPES['builtin_interfaces/msg/Duration']
    header = TYPES['std_msgs/msg/Header'](
        TYPES['builtin_interfaces/msg/Time'](stamp_ns // 10**9, stamp_ns % 10**9), frame)
    message = TYPES['trajectory_msgs/msg/JointTrajectory'](header, names, [
        point(q[i], v[i], a[i], np.zeros(0), duration(int(t // 10**9), int(t % 10**9)))
        for i, t in enumerate(offsets)])
    return bytes(TYPESTORE.serialize_cdr(message, 'trajectory_msgs/msg/JointTrajectory'))


@pytest.mark.parametrize('points, joints, frame', [(1, 1, ''), (3, 6, 'base_link'),
                                                   (5, 2, 'x'), (4, 3, 'odd_fr'),
                                                   (17, 7, 'world')])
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

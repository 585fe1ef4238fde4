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
A pose stream that recovers, over DDS: after a disturbance the node plans on as before.

A first pose away from the platform, a rejected pose, a gap, a pose stamped far in the
future or the past: the rejection is said on ``/diagnostics``, and from 0.5 s after the
disturbance the share of horizons published on time is at least 75 % of that of a clean
stream run just before it, counted over the same poses (on a quiet machine both are 1;
on a shared one consecutive clean runs differ by up to 0.2), and no horizon is still
catching up. The stream runs at horizon 8 (lead 50 ms), which keeps up
on a slow machine too; the bench reports the shorter lags.
"""
import dataclasses
import os

from jerk_planner.config_files import config_path
from jerk_planner.core.poses import load_platform
from jerk_planner.demo import (Client, published_on_time, roll_stream, send_until_acknowledged,
                               stream_pose, stream_poses, wait_for_stream_end)
from jerk_planner.processes import isolated_environment, start_node, stop_node
import numpy as np
import pytest

PARAMS = str(config_path('stewart_platform.yaml'))
LIMITS = (0.385, 3.0, 40.0)
LEAD = 0.05
POSES = 100
DISTURBED = 20
#: Horizons counted from this pose on: 0.5 s of catch-up after the disturbance.
COUNTED = DISTURBED + 25
WAIT = 30.0


@pytest.fixture(scope='module')
def stream(tmp_path_factory):
    """Start a planner streaming at horizon 8 and a servo on this run's domain; a client."""
    from geometry_msgs.msg import PoseStamped
    work = tmp_path_factory.mktemp('stream')
    env = isolated_environment(work / 'ros_log', int(os.environ['ROS_DOMAIN_ID']))
    planner = start_node('ros.planner_node', ['--params-file', PARAMS, '-p', 'stream.horizon:=8',
                                              '-p', f'stream.lead_time:={LEAD}'], env,
                         work / 'planner.log')
    servo = start_node('ros.mock_servo_node', ['-p', f'output_dir:={work}', '-p', 'bag_name:=bag',
                                               '-p', 'settle_time:=0.1'], env, work / 'servo.log')
    client = Client(decode_plans=False)
    publisher = client.node.create_publisher(PoseStamped, '/jerk_planner/pose_stream', 50)
    geometry = load_platform(PARAMS)
    send_until_acknowledged(client, publisher, stream_pose(
        geometry.home_position, [0, 0, 0, 1.0], frame_id='discovery'), WAIT)
    fields = ['client', 'publisher', 'geometry', 'angle']
    state = dataclasses.make_dataclass('Stream', fields)(client, publisher, geometry, 0.0)
    yield state
    client.close()
    for process in (planner, servo):
        stop_node(process)
    for plan in client.decoded_plans:
        assert np.abs(plan.velocities).max() <= LIMITS[0]
        assert np.abs(plan.accelerations).max() <= LIMITS[1]
        assert np.abs(np.diff(plan.accelerations, axis=0)).max() / 1e-3 <= LIMITS[2] * (1 + 1e-9)


def _run(stream, disturb=None, offset_deg=0.0):
    """
    Stream a 2 deg roll (back and forth), disturbed; return its share and its answers.

    A run in which this client itself could not publish on time (its publish call was
    once held 330 ms, which ends the stream) says nothing about the planner: it is
    streamed again, up to three times.
    """
    for _ in range(3):
        outcome = _run_once(stream, disturb, offset_deg)
        if outcome is not None:
            return outcome
        print('the client missed its own cycle by more than two cycles; streaming again')
    pytest.fail('the test client could not publish its stream on time in three runs')


def _run_once(stream, disturb, offset_deg):
    client = stream.client
    target = -2.0 if stream.angle > 0 else 2.0
    messages = roll_stream(stream.geometry, stream.angle + offset_deg, target, POSES)
    if disturb is not None:
        disturb(client, messages)
    first, answers = len(client.decoded_plans), len(client.planner_messages)
    sent = stream_poses(client, stream.publisher, messages, 0.02)
    wait_for_stream_end(client, answers)
    stream.angle = target
    scheduled = np.array([t - index * 20_000_000 for index, t in enumerate(sent)
                          if t is not None])
    if np.ptp(scheduled) > 40_000_000:
        return None
    plans = client.decoded_plans[first:]
    for before, after in zip(plans[:-1], plans[1:]):
        step = (after.stamp_ns - before.stamp_ns) // 1_000_000
        assert step >= 0 and (after.stamp_ns - before.stamp_ns) % 1_000_000 == 0
        index = min(step, before.positions.shape[0] - 1)
        for old, new in zip((before.positions, before.velocities, before.accelerations),
                            (after.positions, after.velocities, after.accelerations)):
            np.testing.assert_allclose(new[0], old[index], atol=1e-9)
    np.testing.assert_allclose(plans[-1].velocities[-1], 0, atol=1e-12)
    share = published_on_time(client.plan_stamps[first:], sent, LEAD, COUNTED)
    counted = sent[COUNTED] + LEAD * 1e9
    behind = [m for m, t in zip(client.planner_messages[answers:],
                                client.planner_message_stamps[answers:])
              if t > counted and ('caught up' in m or 'catching up' in m)]
    assert not behind, f'still catching up 0.5 s after the disturbance: {behind[:3]}'
    return share, client.planner_messages[answers:]


def _clean_share(stream):
    clean, _ = _run(stream)
    print(f'clean stream: {clean:.2f} of the horizons published on time')
    assert clean >= 0.2, 'the clean stream itself was not planned'
    return clean


def _stamped(offset_s):
    def disturb(client, messages):
        now = client.node.get_clock().now().nanoseconds
        # The pose is published about DISTURBED cycles from now.
        stamp = now + int((DISTURBED * 0.02 + offset_s) * 1e9)
        messages[DISTURBED].header.stamp.sec, messages[DISTURBED].header.stamp.nanosec = (
            divmod(stamp, 10**9))
    return disturb


def _nan(client, messages):
    messages[DISTURBED].pose.position.z = float('nan')


def _foreign_frame(client, messages):
    messages[DISTURBED].header.frame_id = 'map'


def _gap(client, messages):
    for index in range(DISTURBED, DISTURBED + 4):
        messages[index] = None


DISTURBANCES = {
    'a first pose 1 deg from the platform': (None, 1.0, None),
    'a NaN pose': (_nan, 0.0, 'poses[0]: non-finite value'),
    'a pose in another frame': (_foreign_frame, 0.0, "header.frame_id: 'map'"),
    'a gap of four cycles (the stream ends and starts again)': (_gap, 0.0, None),
    'a pose stamped 100 s ahead': (_stamped(100.0), 0.0, 's ahead of the node'),
    'a pose stamped 100 s behind': (_stamped(-100.0), 0.0, 's behind the node'),
}


@pytest.mark.parametrize('case', list(DISTURBANCES))
def test_the_stream_recovers_after(stream, case):
    disturb, offset, rejection = DISTURBANCES[case]
    clean = _clean_share(stream)
    share, answers = _run(stream, disturb, offset)
    print(f'{case}: {share:.2f} of the horizons from 0.5 s after it published on time '
          f'(clean {clean:.2f})')
    if rejection is not None:
        assert any(rejection in m for m in answers), answers
    # 75 % of the clean share, less the counting noise of a share that is not 1 (on a
    # busy machine): two standard deviations of a share over the counted poses. A stream
    # that does not recover publishes next to none on time.
    noise = 2 * np.sqrt(clean * (1 - clean) / (POSES - COUNTED))
    assert share >= 0.75 * clean - noise

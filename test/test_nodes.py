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

"""The planner and mock servo as real processes over real DDS, and the servo's bag."""

import contextlib
import dataclasses
import os
from pathlib import Path
import time

from jerk_planner.bags.bag import read_messages
from jerk_planner.codec.trajectory_messages import time_nanoseconds
from jerk_planner.config_files import config_path
from jerk_planner.core.poses import load_platform, poses_from_mapping
from jerk_planner.core.problem_file import read_yaml
from jerk_planner.core.stewart import strokes
from jerk_planner.demo import Client, joint_request, pose_request, send_until_acknowledged
from jerk_planner.processes import isolated_environment, start_node, stop_node, wait_until
import numpy as np
import pytest

PARAMS = str(config_path('stewart_platform.yaml'))
LIMITS = {'velocity': 0.385, 'acceleration': 3.0, 'jerk': 40.0}
WAIT = 30.0
NAMES = [f'leg_{i}' for i in range(1, 7)]


@pytest.fixture(scope='module')
def nodes(tmp_path_factory):
    """Start a planner and a servo on this test run's own DDS domain, and a client."""
    work = tmp_path_factory.mktemp('nodes')
    env = isolated_environment(work / 'ros_log', int(os.environ['ROS_DOMAIN_ID']))
    planner = start_node('ros.planner_node', ['--params-file', PARAMS, '-p',
                                              'replan_lead_time:=0.12'], env, work / 'planner.log')
    servo = start_node('ros.mock_servo_node', ['-p', f'output_dir:={work}', '-p', 'bag_name:=bag',
                                               '-p', 'settle_time:=0.1'], env, work / 'servo.log')
    client = Client()
    started = dataclasses.make_dataclass('Nodes', ['planner', 'servo', 'client', 'work', 'env'])(
        planner, servo, client, work, env)
    yield started
    client.close()
    for process in (started.planner, servo):
        stop_node(process)
    geometry = load_platform(PARAMS)
    for plan in client.plans:
        assert_within_limits(plan)
        positions = _points(plan)[0]
        assert geometry.stroke_min <= positions.min() and positions.max() <= geometry.stroke_max


def _points(message):
    positions = np.array([p.positions for p in message.points])
    velocities = np.array([p.velocities for p in message.points])
    accelerations = np.array([p.accelerations for p in message.points])
    offsets = np.array([time_nanoseconds(p.time_from_start) for p in message.points])
    return positions, velocities, accelerations, offsets


def assert_within_limits(message, period=0.001):
    """Every published point within the limits; jerk from the accelerations' differences."""
    _, velocities, accelerations, _ = _points(message)
    assert np.abs(velocities).max() <= LIMITS['velocity']
    assert np.abs(accelerations).max() <= LIMITS['acceleration']
    assert np.abs(np.diff(accelerations, axis=0)).max() / period <= LIMITS['jerk'] * (1 + 1e-9)


def _send(nodes, publisher, message, plans_before):
    """Send a request; wait for its plan and for the planner's diagnostics about it."""
    answers = len(nodes.client.planner_messages)
    send_until_acknowledged(nodes.client, publisher, message, WAIT)
    nodes.client.wait(lambda: len(nodes.client.plans) > plans_before, WAIT, 'a plan')
    nodes.client.wait(lambda: len(nodes.client.planner_messages) > answers, WAIT,
                      "the planner's diagnostics (another topic, so maybe later)")
    return nodes.client.plans[-1]


def _settled(nodes):
    """
    Bring the command to rest at home with a plan of this test's own; return the strokes.

    So that no test starts from wherever an earlier one left the platform.
    """
    client = nodes.client
    home = np.zeros(len(NAMES))
    if not client.plans:
        # A servo that has had no trajectory yet has no state to start a lone waypoint from.
        _send(nodes, client.joints, joint_request(NAMES, np.vstack([home + 0.001, home]), 1.5),
              0)
    else:
        # From rest: planned from a motion, the way home can overshoot the stroke range
        # (and be refused). The planner's command may be home already where the newest
        # message on the topic is not its plan (a test publishes its own): it then has
        # nothing to plan.
        _wait_until_executed(nodes, client.plans[-1])
        plans, answers = len(client.plans), len(client.planner_messages)
        send_until_acknowledged(client, client.joints, joint_request(NAMES, home[None, :], 1.5),
                                WAIT)
        assert wait_until(lambda: len(client.plans) > plans or any(
            'nothing to plan' in m for m in client.planner_messages[answers:]), WAIT,
            client.spin), client.planner_messages[answers:]
    _wait_until_executed(nodes, client.plans[-1])
    return home


def test_pose_array_in_joint_trajectory_out(nodes):
    data = read_yaml(config_path('example_poses.yaml'))
    positions, quaternions = poses_from_mapping(data)
    plan = _send(nodes, nodes.client.poses, pose_request(positions, quaternions), 0)
    points, velocities, accelerations, offsets = _points(plan)
    assert offsets[-1] % 1_000_000 == 0 and offsets[-1] > 4 * 20_000_000
    assert len(plan.points) == offsets[-1] // 1_000_000 + 1
    assert nodes.client.planner_messages[-1].startswith('extended T from 0.08 s to ')
    np.testing.assert_array_equal(offsets, np.arange(len(plan.points)) * 1_000_000)
    assert list(plan.joint_names) == [f'leg_{i}' for i in range(1, 7)]
    assert plan.header.frame_id == 'base_link' and plan.header.stamp.sec > 0
    geometry = load_platform(PARAMS)
    np.testing.assert_allclose(points[0], strokes(geometry, positions[0], quaternions[0])[0],
                               atol=1e-12)
    np.testing.assert_allclose(points[-1], strokes(geometry, positions[-1], quaternions[-1])[0],
                               atol=1e-12)
    np.testing.assert_allclose(velocities[[0, -1]], 0, atol=1e-12)
    assert_within_limits(plan)


def _parameter_client(nodes, service_type, name):
    client = nodes.client.node.create_client(service_type, f'/jerk_planner/{name}')
    assert client.wait_for_service(timeout_sec=WAIT)
    return client


def _call(nodes, client, request):
    future = client.call_async(request)
    nodes.client.wait(future.done, WAIT, f'{client.srv_name}')
    return future.result()


def test_parameters_file_override_and_rejection(nodes):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters
    get = _parameter_client(nodes, GetParameters, 'get_parameters')
    values = _call(nodes, get, GetParameters.Request(
        names=['limits.jerk', 'replan_lead_time', 'platform.base_radius'])).values
    assert list(values[0].double_array_value) == [40.0] * 6
    assert values[1].double_value == 0.12
    assert values[2].double_value == 0.35
    setter = _parameter_client(nodes, SetParameters, 'set_parameters')
    bad = Parameter(name='limits.velocity', value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[0.1] * 5 + [-1.0]))
    result = _call(nodes, setter, SetParameters.Request(parameters=[bad])).results[0]
    assert not result.successful
    assert result.reason == 'limits.velocity[5]: must be a number from 0.0001 to 100, got -1.0'
    mode = Parameter(name='mode', value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                       string_value='fastest'))
    result = _call(nodes, setter, SetParameters.Request(parameters=[mode])).results[0]
    assert not result.successful and "unknown mode 'fastest'" in result.reason
    values = _call(nodes, get, GetParameters.Request(names=['limits.velocity', 'mode'])).values
    assert list(values[0].double_array_value) == [0.385] * 6
    assert values[1].string_value == 'fixed_time'


def _set_parameters(nodes, **values):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    kinds = {str: ('PARAMETER_STRING', 'string_value'),
             float: ('PARAMETER_DOUBLE', 'double_value')}
    parameters = []
    for name, value in values.items():
        kind, field = kinds[type(value)]
        parameters.append(Parameter(name=name, value=ParameterValue(
            type=getattr(ParameterType, kind), **{field: value})))
    setter = _parameter_client(nodes, SetParameters, 'set_parameters')
    results = _call(nodes, setter, SetParameters.Request(parameters=parameters)).results
    assert all(r.successful for r in results), [r.reason for r in results]


def test_anchored_timing_keeps_via_points_on_their_nominal_times(nodes):
    """Take nominal times from time_from_start and from Path stamps, tolerance 0."""
    from jerk_planner.demo import path_request, timed_joint_request
    names = [f'leg_{i}' for i in range(1, 7)]
    held = _settled(nodes)
    _set_parameters(nodes, timing='anchored', retiming_tolerance=0.0)
    try:
        targets = held + np.array([[0.004] * 6, [0.01] * 6, [0.006] * 6])
        times = [0.3, 0.7, 1.2]
        plan = _send(nodes, nodes.client.joints, timed_joint_request(names, targets, times),
                     len(nodes.client.plans))
        points, _, _, offsets = _points(plan)
        assert offsets[-1] == 1_200_000_000
        for target, due in zip(targets, times):
            np.testing.assert_allclose(points[round(due * 1000)], target, atol=1e-9)
        assert_within_limits(plan)
        assert 'knots within' in nodes.client.planner_messages[-1]
        data = read_yaml(config_path('example_poses.yaml'))
        positions, quaternions = poses_from_mapping(data)
        geometry = load_platform(PARAMS)
        pose_times = 0.6 + 0.4 * np.arange(len(positions))
        plan = _send(nodes, nodes.client.path, path_request(positions, quaternions, pose_times),
                     len(nodes.client.plans))
        points, _, _, offsets = _points(plan)
        assert offsets[-1] == round(pose_times[-1] * 1e9)
        for position, quaternion, due in zip(positions, quaternions, pose_times):
            np.testing.assert_allclose(points[round(due * 1000)],
                                       strokes(geometry, position, quaternion)[0], atol=1e-9)
        assert_within_limits(plan)
    finally:
        _set_parameters(nodes, timing='free')


def _wait_until_executed(nodes, plan):
    """Wait on the ROS clock until ``plan`` has ended (the servo's status may be stale)."""
    end = time_nanoseconds(plan.header.stamp) + _points(plan)[3][-1] + 50_000_000
    clock = nodes.client.node.get_clock()
    nodes.client.wait(lambda: clock.now().nanoseconds > end, WAIT, 'the plan to end')


def test_pose_stream_is_planned_over_a_receding_horizon(nodes):
    """
    Stream one PoseStamped every 20 ms: C2 across every switch, limits, a stop at rest.

    How many horizon plans meet their lead time depends on the machine's load; it is
    printed, and only a few are required (a node that could not keep up got 1 or 2).
    Every plan ends at rest, so a late one never leaves the servo halting from speed.
    """
    from geometry_msgs.msg import PoseStamped
    from scipy.spatial.transform import Rotation
    client = nodes.client
    _settled(nodes)
    publisher = client.node.create_publisher(PoseStamped, '/jerk_planner/pose_stream', 50)
    client.wait(lambda: publisher.get_subscription_count() > 0, WAIT, 'the planner')
    geometry = load_platform(PARAMS)
    identity = np.array([0, 0, 0, 1.0])
    if not np.allclose(client.plans[-1].points[-1].positions,
                       strokes(geometry, geometry.home_position, identity)[0], atol=1e-9):
        home = pose_request(geometry.home_position[None, :], identity[None, :])
        _wait_until_executed(nodes, _send(nodes, client.poses, home, len(client.plans)))
    s = np.linspace(0, 1, 40)
    roll = np.radians(2.0) * (10 * s**3 - 15 * s**4 + 6 * s**5)
    quaternions = Rotation.from_euler('x', roll[:, None]).as_quat()
    position = geometry.home_position
    first, messages_before = len(client.plans), len(client.planner_messages)
    started = time.monotonic()
    for index, quaternion in enumerate(quaternions):
        message = PoseStamped()
        message.header.frame_id = 'base_link'
        message.pose = pose_request(position[None, :], quaternion[None, :]).poses[0]
        publisher.publish(message)
        deadline = started + 0.02 * (index + 1)
        while time.monotonic() < deadline:
            client.spin(max(deadline - time.monotonic(), 0.0))
    target = strokes(geometry, position, quaternions[-1])[0]
    client.wait(lambda: len(client.plans) > first and np.allclose(
        client.plans[-1].points[-1].positions, target, atol=1e-9) and np.allclose(
        client.plans[-1].points[-1].velocities, 0, atol=1e-12), WAIT, 'the stop at rest')
    plans = client.plans[first:]
    answers = client.planner_messages[messages_before:]
    late = sum('too late for its takeover' in m for m in answers)
    print(f'pose_stream: {len(plans)} plans for {len(quaternions)} poses, {late} too late; '
          'not published: ' + '; '.join(m for m in answers if 'infeasible' in m
                                        or 'too late' in m or 'dropped' in m))
    assert len(plans) - 1 >= 3
    for plan in plans:
        np.testing.assert_allclose(plan.points[-1].velocities, 0, atol=1e-12)
        np.testing.assert_allclose(plan.points[-1].accelerations, 0, atol=1e-9)
    for before, after in zip(plans[:-1], plans[1:]):
        switch = time_nanoseconds(after.header.stamp) - time_nanoseconds(before.header.stamp)
        old, new = _points(before), _points(after)
        assert 0 <= switch and switch % 1_000_000 == 0, (switch, before.header, after.header)
        index = min(switch // 1_000_000, len(before.points) - 1)
        for k in range(3):
            np.testing.assert_allclose(new[k][0], old[k][index], atol=1e-9)
        assert_within_limits(after)
    client.wait(lambda: client.planner_messages[-1].startswith('min_time'), WAIT,
                "the stop's diagnostics")
    client.node.destroy_publisher(publisher)


def test_a_lone_pose_after_a_stream_ended_is_still_reached(nodes):
    """A pose three cycles after the last starts a stream of one pose: it gets its stop too."""
    from geometry_msgs.msg import PoseStamped
    from scipy.spatial.transform import Rotation
    client = nodes.client
    _settled(nodes)
    publisher = client.node.create_publisher(PoseStamped, '/jerk_planner/pose_stream', 50)
    client.wait(lambda: publisher.get_subscription_count() > 0, WAIT, 'the planner')
    geometry = load_platform(PARAMS)
    position = geometry.home_position

    def send(roll):
        message = PoseStamped()
        message.header.frame_id = 'base_link'
        quaternion = Rotation.from_euler('x', [[roll]]).as_quat()
        message.pose = pose_request(position[None, :], quaternion).poses[0]
        publisher.publish(message)
        return strokes(geometry, position, quaternion[0])[0]

    def stopped_at(target):
        last = client.plans[-1].points[-1]
        return np.allclose(last.positions, target, atol=1e-9) and np.allclose(
            last.velocities, 0, atol=1e-12)

    target = None
    for roll in np.radians([1.9, 1.8, 1.7]):
        target = send(roll)
        wait_until(lambda: False, 0.02, client.spin)  # the stream's 20 ms cycle
    client.wait(lambda: stopped_at(target), WAIT, "the first stream's stop")
    # Back to where the stream test ended (2 degrees), which the next tests start from.
    lone = send(np.radians(2.0))
    client.wait(lambda: stopped_at(lone), WAIT, 'the stop at the lone pose')
    assert_within_limits(client.plans[-1])
    client.node.destroy_publisher(publisher)
    _wait_until_executed(nodes, client.plans[-1])


def test_solver_time_budget_publishes_only_verified_plans(nodes):
    """A budget the solver cannot meet: a verified plan or an error naming the deadline."""
    from std_srvs.srv import Trigger
    client = nodes.client.node.create_client(Trigger, '/jerk_planner/replan')
    assert client.wait_for_service(timeout_sec=WAIT)
    # Replan repeats the last request from the current state, so give it one that is
    # still under way (a request whose target is reached has nothing left to plan).
    names = [f'leg_{i}' for i in range(1, 7)]
    held = _settled(nodes)
    _send(nodes, nodes.client.joints, joint_request(names, (held + 0.005)[None, :], 3.0),
          len(nodes.client.plans))
    plans = len(nodes.client.plans)
    _set_parameters(nodes, solver_time_budget=1e-9)
    try:
        response = _call(nodes, client, Trigger.Request())
    finally:
        _set_parameters(nodes, solver_time_budget=0.0)
    print(f'solver_time_budget 1 ns: success {response.success}: {response.message}')
    if response.success:
        nodes.client.wait(lambda: len(nodes.client.plans) > plans, WAIT, 'the plan')
        assert_within_limits(nodes.client.plans[-1])
    else:
        assert 'deadline' in response.message
        assert len(nodes.client.plans) == plans
    plans = len(nodes.client.plans)
    response = _call(nodes, client, Trigger.Request())
    assert response.success and 'deadline' not in response.message
    nodes.client.wait(lambda: len(nodes.client.plans) > plans, WAIT, 'the replanned plan')


def test_bad_request_is_rejected_and_the_last_plan_stays(nodes):
    _settled(nodes)
    plans = len(nodes.client.plans)
    last = nodes.client.plans[-1]
    positions = np.array([[0, 0, 0.45], [0, 0, float('nan')]])
    quaternions = np.array([[0, 0, 0, 1.0], [0, 0, 0, 1.0]])
    answers = len(nodes.client.planner_messages)
    nodes.client.poses.publish(pose_request(positions, quaternions))
    rejection = 'request rejected: poses[1]: non-finite value'
    nodes.client.wait(lambda: rejection in nodes.client.planner_messages[answers:], WAIT,
                      'the rejection (diagnostics of an earlier plan may come first)')
    late = []
    from trajectory_msgs.msg import JointTrajectory
    from jerk_planner.ros.planner_node import TRAJECTORY_QOS
    nodes.client.node.create_subscription(JointTrajectory, '/jerk_planner/joint_trajectory',
                                          late.append, TRAJECTORY_QOS)
    nodes.client.wait(lambda: late, WAIT, 'the latched plan for a late subscriber')
    assert len(late) == 1 and late[0].header.stamp == last.header.stamp
    assert len(nodes.client.plans) == plans


def _stream_pose(geometry, stamp_ns):
    from geometry_msgs.msg import PoseStamped
    message = PoseStamped()
    message.header.frame_id = 'base_link'
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 10**9)
    message.pose = pose_request(geometry.home_position[None, :],
                                np.array([[0, 0, 0, 1.0]])).poses[0]
    return message


def test_absurd_times_sizes_and_stamps_are_refused_before_planning(nodes):
    """Each is refused naming the field, before it is acknowledged; nothing is planned."""
    from geometry_msgs.msg import PoseArray, PoseStamped
    from jerk_planner.demo import path_request, timed_joint_request
    client = nodes.client
    geometry = load_platform(PARAMS)
    names = [f'leg_{i}' for i in range(1, 7)]
    held = _settled(nodes)
    targets = held + np.array([[0.004] * 6, [0.01] * 6, [0.006] * 6])
    far = targets.copy()
    far[1, 0] = 1e9
    data = read_yaml(config_path('example_poses.yaml'))
    positions, quaternions = poses_from_mapping(data)
    stream = client.node.create_publisher(PoseStamped, '/jerk_planner/pose_stream', 50)
    client.wait(lambda: stream.get_subscription_count() > 0, WAIT, 'the planner')
    now = client.node.get_clock().now().nanoseconds
    bad = [
        (client.joints, joint_request(names, targets, 1e9),
         'time_from_start: the last waypoint is due at 1e+09 s, beyond max_execution_time 60 s'),
        (client.joints, joint_request(names, far, 2.0),
         'waypoints[1]: leg_1 stroke 1e+09 m is beyond stroke_max 0.1 m'),
        (client.path, path_request(positions, quaternions,
                                   1e8 * np.arange(1, len(positions) + 1)),
         'poses[-1].header.stamp: the last waypoint is due at'),
        (client.joints, timed_joint_request(names, targets, [0.5, 0.3, 1.0]),
         'points[1].time_from_start: 0.3 s is not after point 0 (0.5 s)'),
        (client.joints, timed_joint_request(names, targets, [0.5, 0.5, 1.0]),
         'points[1].time_from_start: 0.5 s is not after point 0 (0.5 s)'),
        (client.joints, timed_joint_request(names, targets, [-3.0, -2.0, -1.0]),
         'points[0].time_from_start: -3 s is negative'),
        (client.poses, PoseArray(), 'waypoints: the request has no waypoints'),
        (stream, _stream_pose(geometry, now + 10**17), 's ahead of the node'),
        (stream, _stream_pose(geometry, now - 10 * 10**9), 's behind the node'),
    ]
    plans, acknowledged = len(client.plans), client.acknowledgements
    for publisher, message, reason in bad:
        answers = len(client.planner_messages)
        publisher.publish(message)
        client.wait(lambda: any(reason in m for m in client.planner_messages[answers:]), WAIT,
                    f'the rejection {reason!r}')
        assert client.planner_messages[-1].startswith('request rejected: ')
    assert client.acknowledgements == acknowledged and len(client.plans) == plans
    client.node.destroy_publisher(stream)
    assert nodes.planner.poll() is None


def test_parameters_out_of_their_physical_range_are_refused(nodes):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    setter = _parameter_client(nodes, SetParameters, 'set_parameters')
    double = ParameterType.PARAMETER_DOUBLE
    cases = [
        (Parameter(name='frame_id', value=ParameterValue(
            type=ParameterType.PARAMETER_STRING, string_value='')), 'frame_id: must name a frame'),
        (Parameter(name='limits.acceleration', value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[1e-300] * 6)),
         'limits.acceleration[0]: must be a number from 0.001 to 10000, got 1e-300'),
        (Parameter(name='execution_time', value=ParameterValue(type=double, double_value=100.0)),
         'execution_time: 100 s is beyond max_execution_time 60 s'),
        (Parameter(name='max_execution_time', value=ParameterValue(type=double,
                                                                   double_value=1e6)),
         'max_execution_time'),
    ]
    for parameter, reason in cases:
        result = _call(nodes, setter, SetParameters.Request(parameters=[parameter])).results[0]
        assert not result.successful and reason in result.reason, result.reason


def test_replan_service_answers_and_republishes(nodes):
    from std_srvs.srv import Trigger
    client = nodes.client.node.create_client(Trigger, '/jerk_planner/replan')
    assert client.wait_for_service(timeout_sec=WAIT)
    # A request still under way: replan plans it again from the current state.
    held = _settled(nodes)
    _send(nodes, nodes.client.joints, joint_request(NAMES, (held + 0.005)[None, :], 3.0),
          len(nodes.client.plans))
    plans = len(nodes.client.plans)
    response = _call(nodes, client, Trigger.Request())
    assert response.success, response.message
    assert response.message.startswith('T=') and 'peak ratios' in response.message
    nodes.client.wait(lambda: len(nodes.client.plans) > plans, WAIT, 'the replanned trajectory')
    assert_within_limits(nodes.client.plans[-1])


def test_replanning_mid_motion_keeps_the_command_continuous(nodes):
    names = [f'leg_{i}' for i in range(1, 7)]
    long_move = np.array([[0.0] * 6, [0.01] * 6, [-0.01] * 6, [0.0] * 6])
    plans = len(nodes.client.plans)
    nodes.client.wait(lambda: nodes.client.servo.get('state') == 'idle', WAIT,
                      'the servo to finish the earlier plans')
    logged = int(nodes.client.servo.get('samples_logged', 0))
    first = _send(nodes, nodes.client.joints, joint_request(names, long_move, 2.0), plans)
    nodes.client.wait(lambda: int(nodes.client.servo.get('samples_logged', 0)) > logged + 300,
                      WAIT, 'the servo to execute part of the first plan')
    target = np.array([[0.02, 0.0, 0.0, 0.0, 0.0, -0.02]])
    client = nodes.client
    send_until_acknowledged(client, client.joints, joint_request(names, target, 1.0), WAIT)
    client.wait(lambda: np.allclose(client.plans[-1].points[-1].positions, target[0]), WAIT,
                'the plan to the target')
    # The plan it took over from is the last one that began before it: a request sent
    # twice (no acknowledgement within 2 s, under load) is planned twice, and the second
    # plan replaces the first at its start if that has not come yet (the same stamp).
    second = client.plans[-1]
    first = next(plan for plan in reversed(client.plans[plans:-1])
                 if time_nanoseconds(plan.header.stamp) < time_nanoseconds(second.header.stamp))
    switch = time_nanoseconds(second.header.stamp) - time_nanoseconds(first.header.stamp)
    old, new = _points(first), _points(second)
    assert 0 < switch < old[3][-1] and switch % 1_000_000 == 0
    index = switch // 1_000_000
    for k in range(3):
        np.testing.assert_allclose(new[k][0], old[k][index], atol=1e-9)
    assert_within_limits(second)


def test_servo_refuses_a_trajectory_that_would_jump(nodes):
    """E.g. from a restarted planner that does not know where the servo is."""
    from jerk_planner.codec.cdr import encode_joint_trajectory
    from jerk_planner.ros.planner_node import TRAJECTORY_QOS
    from trajectory_msgs.msg import JointTrajectory
    client = nodes.client
    held = _settled(nodes)
    client.wait(lambda: client.servo.get('state') == 'idle', WAIT, 'the servo to hold')
    refused = int(client.servo.get('trajectories_refused', 0))
    publisher = client.node.create_publisher(JointTrajectory, '/jerk_planner/joint_trajectory',
                                             TRAJECTORY_QOS)
    client.wait(lambda: publisher.get_subscription_count() > 1, WAIT, 'the servo')
    start = client.node.get_clock().now().nanoseconds + 200_000_000
    far = np.tile(held + 0.005, (101, 1))
    publisher.publish(encode_joint_trajectory([f'leg_{i}' for i in range(1, 7)], 'base_link',
                                              start, np.arange(101) * 1_000_000, far,
                                              np.zeros_like(far), np.zeros_like(far)))
    client.wait(lambda: int(client.servo.get('trajectories_refused', 0)) > refused, WAIT,
                'the servo to refuse the jump')
    client.node.destroy_publisher(publisher)


def _kill_and_restart_planner(nodes, log_name):
    """SIGKILL the planner, start a new one; return the servo's received and refused counts."""
    import signal
    nodes.planner.send_signal(signal.SIGKILL)
    nodes.planner.wait()
    received = int(nodes.client.servo.get('trajectories_received', 0))
    refused = int(nodes.client.servo.get('trajectories_refused', 0))
    nodes.planner = start_node('ros.planner_node', ['--params-file', PARAMS], nodes.env,
                               nodes.work / log_name)
    nodes.client.wait(
        lambda: nodes.client.node.count_subscribers('/mock_servo/joint_states') > 0, WAIT,
        "the new planner's subscription to the servo's joint states")
    return received, refused


def test_restarted_planner_starts_from_where_the_servo_holds(nodes):
    """Kill the planner; a new one learns the servo's position from its joint states."""
    client = nodes.client
    names = [f'leg_{i}' for i in range(1, 7)]
    held = _settled(nodes) + 0.01
    _send(nodes, client.joints, joint_request(names, held[None, :], 1.0), len(client.plans))
    client.wait(lambda: client.servo.get('state') == 'idle', WAIT, 'the servo to hold')
    received, refused = _kill_and_restart_planner(nodes, 'planner_restarted.log')
    target = held + 0.004
    plans = len(client.plans)
    _send(nodes, client.joints, joint_request(names, target[None, :], 1.0), plans)
    # The new planner's first plan: a request sent twice (its acknowledgement lost before
    # the new planner's diagnostics were discovered) is planned again from the first plan.
    plan = client.plans[plans]
    np.testing.assert_allclose(plan.points[0].positions, held, atol=1e-6)
    np.testing.assert_allclose(plan.points[-1].positions, target, atol=1e-12)
    client.wait(lambda: int(client.servo.get('trajectories_received', 0)) > received, WAIT,
                'the servo to take the new plan')
    client.wait(lambda: client.servo.get('state') == 'idle', WAIT, 'the servo to finish it')
    assert int(client.servo.get('trajectories_refused', 0)) == refused


def test_planner_restarted_mid_motion_takes_over_from_the_servos_command(nodes):
    """Kill the planner while the servo moves; the new plan continues its command, C2."""
    client = nodes.client
    names = [f'leg_{i}' for i in range(1, 7)]
    held = _settled(nodes)
    first = _send(nodes, client.joints, joint_request(names, (held + 0.03)[None, :], 20.0),
                  len(client.plans))
    first_stamp = time_nanoseconds(first.header.stamp)
    clock = client.node.get_clock()
    client.wait(lambda: clock.now().nanoseconds > first_stamp + 500_000_000, WAIT,
                'the motion to be under way')
    received, refused = _kill_and_restart_planner(nodes, 'planner_restarted_moving.log')
    # Where a request was sent twice (no acknowledgement within 2 s: under load, or lost
    # before the new planner's diagnostics were discovered), it is planned twice, the
    # second plan taking over from the first: the old plan is the last one of the killed
    # planner, and the new plan the first of the new planner.
    plans = len(client.plans)
    old = client.plans[-1]
    old_stamp = time_nanoseconds(old.header.stamp)
    _send(nodes, client.joints, joint_request(names, (held - 0.01)[None, :], 3.0), plans)
    plan = client.plans[plans]
    offset = time_nanoseconds(plan.header.stamp) - old_stamp
    index = offset // 1_000_000
    assert offset % 1_000_000 == 0 and 0 < index < len(old.points) - 1
    before, after = _points(old), _points(plan)
    assert np.abs(before[1][index]).max() > 1e-4
    for k in range(3):
        np.testing.assert_allclose(after[k][0], before[k][index], rtol=0, atol=1e-12)
    client.wait(lambda: int(client.servo.get('trajectories_received', 0)) > received, WAIT,
                'the servo to take the new plan')
    _wait_until_executed(nodes, plan)
    assert int(client.servo.get('trajectories_refused', 0)) == refused


def _rss_kib(pid):
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    raise AssertionError(f'no VmRSS for {pid}')


def test_load_of_200_requests_per_second_keeps_the_node_responsive(nodes):
    """
    Send 200 PoseArrays per second for 10 s, and query parameters and replan meanwhile.

    Newest wins, memory stays bounded, every plan is valid (checked at teardown). Service
    times are printed, not asserted: they are wall-clock times on a shared machine.
    """
    from rcl_interfaces.srv import GetParameters
    from std_srvs.srv import Trigger
    client = nodes.client
    geometry = load_platform(PARAMS)
    get = _parameter_client(nodes, GetParameters, 'get_parameters')
    replan = client.node.create_client(Trigger, '/jerk_planner/replan')
    assert replan.wait_for_service(timeout_sec=WAIT)
    send_until_acknowledged(client, client.poses, pose_request(
        geometry.home_position[None, :], np.array([[0, 0, 0, 1.0]])), WAIT)
    memory_before = _rss_kib(nodes.planner.pid)
    rolls = np.radians(np.linspace(-3, 3, 2000))
    answers = {'parameters': [], 'replan': []}
    pending = []
    started = time.monotonic()
    for index, roll in enumerate(rolls):
        quaternions = np.array([[np.sin(r / 2), 0, 0, np.cos(r / 2)] for r in (0, roll)])
        positions = np.tile(geometry.home_position, (2, 1))
        client.poses.publish(pose_request(positions, quaternions))
        if index % 100 == 50:
            request = GetParameters.Request(names=['limits.jerk'])
            pending.append(('parameters', time.monotonic(), get.call_async(request)))
            pending.append(('replan', time.monotonic(), replan.call_async(Trigger.Request())))
        for entry in [p for p in pending if p[2].done()]:
            answers[entry[0]].append(time.monotonic() - entry[1])
            pending.remove(entry)
        deadline = started + 0.005 * (index + 1)
        while time.monotonic() < deadline:
            client.spin(max(deadline - time.monotonic(), 0.0))
    elapsed = time.monotonic() - started
    client.wait(lambda: not any(not p[2].done() for p in pending), WAIT, 'the service answers')
    for name, sent, future in pending:
        answers[name].append(time.monotonic() - sent)
    target = strokes(geometry, geometry.home_position,
                     np.array([np.sin(rolls[-1] / 2), 0, 0, np.cos(rolls[-1] / 2)]))[0]
    client.wait(lambda: np.allclose(client.plans[-1].points[-1].positions, target,
                                    atol=1e-12), WAIT, 'the plan of the newest request')
    memory_after = _rss_kib(nodes.planner.pid)
    print(f'load: {len(rolls)} requests in {elapsed:.1f} s; parameter answers '
          f'max {max(answers["parameters"]) * 1e3:.0f} ms, replan answers max '
          f'{max(answers["replan"]) * 1e3:.0f} ms; planner RSS {memory_before} -> '
          f'{memory_after} KiB')
    assert len(answers['parameters']) == len(answers['replan']) == 20
    assert memory_after - memory_before < 50_000


def test_servo_bag_reads_back_with_two_independent_readers(nodes, tmp_path):
    """A servo of its own executes a motion and stops cleanly; both readers read its bag."""
    held = _settled(nodes)
    servo = start_node('ros.mock_servo_node', ['--params-file',
                                               str(config_path('mock_servo.yaml')),
                                               '-p', f'output_dir:={tmp_path}', '-p',
                                               'bag_name:=readback'], nodes.env,
                       tmp_path / 'servo.log')
    try:
        client = nodes.client
        client.wait(lambda: client.servo.get('bag', '').endswith('readback'), WAIT,
                    'the second servo to report')

        def logged():
            # Both servos report on /diagnostics: this one's count.
            return client.servo.get('bag', '').endswith('readback') and int(
                client.servo.get('samples_logged', 0)) > 1000

        # A plan published before the planner has discovered this servo reaches it only
        # when latched, after its end (seen with 2.8 s of discovery): move again.
        for offset in (0.01, 0.0, 0.01):
            plan = _send(nodes, client.joints,
                         joint_request(NAMES, (held + offset)[None, :], 2.0),
                         len(client.plans))
            _wait_until_executed(nodes, plan)
            if wait_until(logged, 2.0, client.spin):
                break
        assert logged(), client.servo
    finally:
        assert stop_node(servo) == 0
    bag = tmp_path / 'readback'
    assert (bag / 'metadata.yaml').is_file()
    contents = read_messages(bag)
    assert not contents.truncated
    assert contents.types['/mock_servo/commanded'] == 'sensor_msgs/msg/JointState'
    assert contents.types['/jerk_planner/joint_trajectory'] == (
        'trajectory_msgs/msg/JointTrajectory')
    commanded = [m for _, m in contents.topics['/mock_servo/commanded']]
    actual = [m for _, m in contents.topics['/mock_servo/actual']]
    error = [m for _, m in contents.topics['/mock_servo/tracking_error']]
    assert len(commanded) == len(actual) == len(error) > 1000
    stamps = np.array([time_nanoseconds(m.header.stamp) for m in commanded])
    steps = np.diff(stamps)
    assert np.all(steps % 1_000_000 == 0)
    assert np.count_nonzero(steps == 1_000_000) > 0.9 * steps.size
    for c, a, e in zip(commanded[::97], actual[::97], error[::97]):
        np.testing.assert_array_equal(np.array(e.position), np.array(c.position) - a.position)
    velocities = np.array([m.velocity for m in commanded])
    contiguous = np.flatnonzero(steps == 1_000_000)
    second_difference = velocities[contiguous[1:] + 1] - 2 * velocities[contiguous[1:]] + (
        velocities[contiguous[1:] - 1])
    consecutive = contiguous[1:] - contiguous[:-1] == 1
    assert np.abs(second_difference[consecutive]).max() / 1e-6 <= LIMITS['jerk'] * (1 + 1e-6)
    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics['/mock_servo/actual'] == 'sensor_msgs/msg/JointState'
        count = 0
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            count += 1
        assert count == sum(len(v) for v in contents.topics.values())


def test_killed_servo_leaves_a_bag_readable_to_its_last_flush(nodes, tmp_path, capsys):
    """SIGKILL mid-run: no metadata.yaml, no footer, but every flushed step is readable."""
    import signal
    from jerk_planner.bags.bag_analysis import analyze_bag
    env = isolated_environment(tmp_path / 'ros_log', int(os.environ['ROS_DOMAIN_ID']))
    servo = start_node('ros.mock_servo_node', ['--params-file',
                                               str(config_path('mock_servo.yaml')),
                                               '-p', f'output_dir:={tmp_path}', '-p',
                                               'bag_name:=killed'], env, tmp_path / 'servo.log')
    try:
        names = [f'leg_{i}' for i in range(1, 7)]
        plans = len(nodes.client.plans)
        nodes.client.wait(lambda: nodes.client.servo.get('bag', '').endswith('killed'), WAIT,
                          'the second servo to report')
        request = joint_request(names, np.array([[0.0] * 6, [0.01] * 6]), 3.0)
        send_until_acknowledged(nodes.client, nodes.client.joints, request, WAIT)
        nodes.client.wait(lambda: len(nodes.client.plans) > plans, WAIT, 'a plan')
        nodes.client.wait(lambda: nodes.client.servo.get('bag', '').endswith('killed') and int(
            nodes.client.servo.get('samples_logged', 0)) > 1000, WAIT, 'a second of logging')
    finally:
        servo.send_signal(signal.SIGKILL)
        servo.wait()
    bag = tmp_path / 'killed'
    assert not (bag / 'metadata.yaml').exists()
    analysis = analyze_bag(bag)
    assert analysis.run.truncated
    assert analysis.report.times.size >= 750
    steps = np.diff(analysis.report.times)
    assert np.all(np.abs(steps * 1e3 - np.round(steps * 1e3)) < 1e-6) and np.all(steps > 0)
    assert np.count_nonzero(np.isclose(steps, 1e-3, rtol=0, atol=1e-9)) > 0.9 * steps.size
    assert 'ends early' in capsys.readouterr().err
    from jerk_planner.cli import main
    from rosbags.highlevel import AnyReader
    # Without its metadata.yaml the killed bag is no bag to rosbags (nor to ros2 bag).
    with pytest.raises(FileNotFoundError, match='metadata'):
        with AnyReader([bag]):
            pass
    assert main(['recover', str(bag), '--out', str(tmp_path / 'recovered')]) == 0
    kept = read_messages(bag)
    with AnyReader([tmp_path / 'recovered']) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = {}
        for connection, stamp, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    assert {topic: types[topic] for topic in kept.types} == kept.types
    assert counts == {topic: len(messages) for topic, messages in kept.topics.items()}


def test_bag_folder_stays_inside_the_output_dir(tmp_path):
    from jerk_planner.ros.mock_servo_node import confined_bag_directory
    assert confined_bag_directory(tmp_path, 'run1') == (tmp_path / 'run1').resolve()
    for name in ('../escape', '/etc/bag', '.', '', 'a/../../b'):
        with pytest.raises(ValueError, match=r'bag_name: .* must name a folder inside'):
            confined_bag_directory(tmp_path, name)


def test_generated_bad_and_good_messages_never_break_the_node(nodes):
    """Hypothesis over PoseArray and JointTrajectory requests to the running planner."""
    from hypothesis import given, HealthCheck, settings, strategies as st
    finite = st.floats(-0.05, 0.05)
    anything = st.one_of(finite, st.just(float('nan')), st.just(float('inf')))
    pose = st.tuples(st.tuples(finite, finite, st.floats(0.40, 0.50) | anything),
                     st.tuples(anything, anything, anything, st.floats(-2.0, 2.0)))
    poses = st.lists(pose, min_size=0, max_size=5)
    names = st.lists(st.sampled_from([f'leg_{i}' for i in range(1, 8)]), min_size=5,
                     max_size=7)
    joints = st.tuples(names, st.lists(st.lists(finite, min_size=5, max_size=7), min_size=1,
                                       max_size=4), st.sampled_from(['', 'base_link', 'map']))
    client = nodes.client
    _settled(nodes)

    @settings(max_examples=25, deadline=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(request=st.one_of(poses.map(lambda p: ('poses', p)), joints.map(
        lambda j: ('joints', j))))
    def check(request):
        answers = client.acknowledgements + len(client.planner_messages)
        plans = len(client.plans)
        kind, data = request
        if kind == 'poses':
            message = pose_request(np.array([p for p, _ in data]).reshape(-1, 3),
                                   np.array([q for _, q in data]).reshape(-1, 4))
            client.poses.publish(message)
        else:
            joint_names, rows, frame = data
            message = joint_request(joint_names, np.array([[0.0] * len(joint_names)]), 0.0)
            from trajectory_msgs.msg import JointTrajectoryPoint
            message.points = [JointTrajectoryPoint(positions=[float(v) for v in row])
                              for row in rows]
            message.header.frame_id = frame
            client.joints.publish(message)
        client.wait(lambda: client.acknowledgements + len(client.planner_messages) > answers,
                    WAIT, 'an answer to every request')
        if client.planner_messages and client.planner_messages[-1].startswith('request'):
            assert 'rejected: ' in client.planner_messages[-1]
        client.wait(lambda: len(client.plans) >= plans, WAIT, 'the plans to settle')
        for plan in client.plans[plans:]:
            assert_within_limits(plan)
        assert nodes.planner.poll() is None

    check()


@contextlib.contextmanager
def _client_on_domain(domain, name):
    """Yield a node and a function that spins it, on another DDS domain than the fixture's."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = rclpy.create_node(name, context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        yield node, lambda seconds: executor.spin_once(timeout_sec=seconds)
    finally:
        rclpy.try_shutdown(context=context)


def test_planners_on_different_domains_never_see_each_other(nodes, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from trajectory_msgs.msg import JointTrajectory
    domain = int(os.environ['ROS_DOMAIN_ID']) % 100 + 1
    env = isolated_environment(tmp_path / 'ros_log', domain)
    other = start_node('ros.planner_node', ['--params-file', PARAMS], env, tmp_path / 'other.log')
    try:
        with _client_on_domain(domain, 'other_domain_client') as (node, spin):
            answers = []
            node.create_subscription(DiagnosticArray, '/diagnostics', answers.append, 10)
            publisher = node.create_publisher(JointTrajectory, '/jerk_planner/joint_waypoints',
                                              10)
            before = (nodes.client.acknowledgements, len(nodes.client.plans))
            names = [f'leg_{i}' for i in range(1, 7)]
            request = joint_request(names, np.array([[0.0] * 6, [0.002] * 6]), 1.0)
            assert wait_until(lambda: publisher.get_subscription_count() > 0, WAIT, spin)
            for _ in range(10):
                publisher.publish(request)
                if wait_until(lambda: answers, 2.0, spin):
                    break
            assert answers, 'the planner on the other domain did not answer'
            wait_until(lambda: False, 1.0, nodes.client.spin)  # a window to observe absence
            # This domain's planner acknowledges every request it receives: it got none.
            assert (nodes.client.acknowledgements, len(nodes.client.plans)) == before
            assert nodes.client.node.count_publishers('/jerk_planner/joint_waypoints') == 1
    finally:
        stop_node(other)


def test_a_single_waypoint_before_the_servo_has_a_state_is_rejected_saying_why(tmp_path):
    """A servo that has executed nothing publishes no joint state; the planner says so."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseArray
    domain = int(os.environ['ROS_DOMAIN_ID']) % 100 + 2
    env = isolated_environment(tmp_path / 'ros_log', domain)
    planner = start_node('ros.planner_node', ['--params-file', PARAMS], env,
                         tmp_path / 'planner.log')
    servo = start_node('ros.mock_servo_node', ['-p', f'output_dir:={tmp_path}'], env,
                       tmp_path / 'servo.log')
    try:
        with _client_on_domain(domain, 'single_waypoint_client') as (node, spin):
            messages = []
            node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: messages.extend(
                s.message for s in m.status), 10)
            publisher = node.create_publisher(PoseArray, '/jerk_planner/waypoints', 10)
            assert wait_until(lambda: publisher.get_subscription_count() > 0, WAIT, spin)
            geometry = load_platform(PARAMS)
            request = pose_request(geometry.home_position[None, :],
                                   np.array([[0, 0, 0, 1.0]]))
            expected = 'waypoints: a single waypoint needs the current position'
            for _ in range(10):  # until this node's diagnostics subscription has matched
                publisher.publish(request)
                if wait_until(lambda: any(expected in m for m in messages), 2.0, spin):
                    break
            rejection = next((m for m in messages if expected in m), messages)
            assert '/mock_servo/joint_states' in rejection and 'send the start' in rejection
    finally:
        stop_node(planner)
        stop_node(servo)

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
The nodes as ROS 2 users and their tools expect them, over DDS, each test on its own domain.

What ``ros2 param dump`` and ``describe`` do, a request published once and read back
afterwards, replanning with the current parameters, a servo restarted from its own dump,
a servo started after a plan ended, and a real drive's joint states.
"""
import contextlib
import itertools
import os
import subprocess

from jerk_planner.config_files import config_path
from jerk_planner.core.poses import load_platform, poses_from_mapping
from jerk_planner.core.problem_file import read_yaml
from jerk_planner.core.stewart import strokes
from jerk_planner.demo import joint_request, pose_request, roll_request
from jerk_planner.processes import isolated_environment, start_node, stop_node, wait_until
import numpy as np
import pytest
import yaml

PARAMS = str(config_path('stewart_platform.yaml'))
WAIT = 30.0
NAMES = [f'leg_{i}' for i in range(1, 7)]
#: A planner that reads no servo state (none runs): its first plan does not wait for one.
NO_SERVO = ('--params-file', PARAMS, '-p', "state_topic:=''")
_DOMAINS = itertools.count(11)


def _domain():
    """
    Return another domain than this test run's own (the other test modules' nodes).

    Within 1-101, the IDs whose DDS ports stay clear of Linux's ephemeral ports.
    """
    return (int(os.environ['ROS_DOMAIN_ID']) + next(_DOMAINS)) % 101 + 1


@contextlib.contextmanager
def _graph(tmp_path, planner=('--params-file', PARAMS), servo=None, domain=None):
    """Start a planner (and a servo) on a fresh domain; yield a client node and its spin."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    domain = _domain() if domain is None else domain
    env = isolated_environment(tmp_path / f'ros_log_{domain}', domain)
    processes = []
    if planner is not None:
        processes.append(start_node('ros.planner_node', list(planner), env,
                                    tmp_path / f'planner_{domain}.log'))
    if servo is not None:
        processes.append(start_node('ros.mock_servo_node', list(servo), env,
                                    tmp_path / f'servo_{domain}.log'))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = rclpy.create_node('conventions_client', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        yield node, lambda seconds: executor.spin_once(timeout_sec=seconds), processes
    finally:
        rclpy.try_shutdown(context=context)
        for process in processes:
            stop_node(process)


def _call(node, spin, service_type, name, request):
    """
    Call a service, again if no answer comes in 10 s.

    A request sent as soon as the service is discovered can be lost while the server has
    not yet discovered this client (seen under load).
    """
    client = node.create_client(service_type, name)
    assert wait_until(client.service_is_ready, WAIT, spin), name
    for _ in range(3):
        future = client.call_async(request)
        if wait_until(future.done, 10.0, spin):
            return future.result()
        client.remove_pending_request(future)
    raise AssertionError(f'{name}: no answer to three calls')


def _all_parameters(node, spin, target):
    """Do what ``ros2 param dump`` does: list every name, then get them all in one call."""
    from rcl_interfaces.srv import GetParameters, ListParameters
    from rclpy.parameter import parameter_value_to_python
    names = list(_call(node, spin, ListParameters, f'{target}/list_parameters',
                       ListParameters.Request()).result.names)
    values = _call(node, spin, GetParameters, f'{target}/get_parameters',
                   GetParameters.Request(names=names)).values
    assert len(values) == len(names), 'get_parameters answered nothing for some name'
    return {name: parameter_value_to_python(value) for name, value in zip(names, values)}


def _dump(parameters, node_name, path):
    """Write parameters as ``ros2 param dump`` does; skip the ones rclpy adds itself."""
    values = {k: list(v) if isinstance(v, (list, tuple)) else v for k, v in parameters.items()
              if k not in ('use_sim_time', 'start_type_description_service')}
    path.write_text(yaml.safe_dump({node_name: {'ros__parameters': values}}))
    return path


def test_a_parameter_dump_restarts_the_same_planner(tmp_path):
    with _graph(tmp_path) as (node, spin, _):
        first = _all_parameters(node, spin, '/jerk_planner')
        # Its helper node (what the servo does, until the first plan) is hidden from
        # `ros2 node list`, which leaves out names with a leading underscore.
        assert wait_until(lambda: '_jerk_planner_servo_state' in node.get_node_names(),
                          WAIT, spin)
        assert 'jerk_planner_servo_state' not in node.get_node_names()
    assert first['platform.stroke_max'] == 0.1 and first['instruction_cycle'] == 0.02
    assert all(value is not None for value in first.values())
    dump = _dump(first, '/jerk_planner', tmp_path / 'dump.yaml')
    with _graph(tmp_path, planner=('--params-file', str(dump))) as (node, spin, _):
        second = _all_parameters(node, spin, '/jerk_planner')
    assert second == first


def test_every_parameter_describes_itself_and_the_servo_gains_change_while_running(tmp_path):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import DescribeParameters, SetParameters
    numbers = (ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER,
               ParameterType.PARAMETER_DOUBLE_ARRAY)
    choices = {'mode': ('fixed_time', 'min_time', 'time_jerk'),
               'on_infeasible': ('reject', 'extend_time'), 'timing': ('free', 'anchored')}
    with _graph(tmp_path, servo=('-p', f'output_dir:={tmp_path}')) as (node, spin, _):
        described = {}
        for target in ('/jerk_planner', '/mock_servo'):
            names = [n for n in _all_parameters(node, spin, target)
                     if n not in ('use_sim_time', 'start_type_description_service')]
            descriptors = _call(node, spin, DescribeParameters,
                                f'{target}/describe_parameters',
                                DescribeParameters.Request(names=names)).descriptors
            described.update({f'{target}/{n}': d for n, d in zip(names, descriptors)})
        for key, descriptor in described.items():
            assert key.endswith('/' + descriptor.name), key
            assert descriptor.description, key
            if descriptor.type in numbers and '/platform.' not in key:
                assert descriptor.floating_point_range or descriptor.integer_range, key
        for name, values in choices.items():
            assert all(v in described[f'/jerk_planner/{name}'].description for v in values)
        assert described['/mock_servo/actuator.stiffness'].read_only
        assert not described['/mock_servo/actuator.position_gain'].read_only

        def set_servo(name, value):
            return _call(node, spin, SetParameters, '/mock_servo/set_parameters',
                         SetParameters.Request(parameters=[Parameter(
                             name=name, value=ParameterValue(
                                 type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
                         ).results[0]
        assert set_servo('actuator.position_gain', 1.5e5).successful
        refused = set_servo('actuator.velocity_gain', -1.0)
        assert not refused.successful and 'actuator.velocity_gain' in refused.reason
        assert not set_servo('actuator.stiffness', 1e5).successful


def _latched(node, topic, message_type):
    """Subscribe as `ros2 topic echo --qos-durability transient_local` does."""
    from jerk_planner.ros.planner_node import LATCHED
    received = []
    node.create_subscription(message_type, topic, received.append, LATCHED)
    return received


def _listen(node):
    """Subscribe to the planner's messages on /diagnostics and to its latched plans."""
    from diagnostic_msgs.msg import DiagnosticArray
    from trajectory_msgs.msg import JointTrajectory
    messages = []
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: messages.extend(
        s.message for s in m.status), 10)
    return messages, _latched(node, '/jerk_planner/joint_trajectory', JointTrajectory)


def _publish_until_planned(spin, publisher, message, plans):
    """Publish until a plan comes: the planner may not have discovered this publisher yet."""
    assert wait_until(lambda: publisher.get_subscription_count() > 0, WAIT, spin)
    for _ in range(10):
        publisher.publish(message)
        if wait_until(lambda: plans, 3.0, spin):
            return
    raise AssertionError(f'no plan for a request on {publisher.topic_name}')


def test_a_request_published_once_is_answered_on_a_latched_status(tmp_path):
    """``ros2 topic pub --once``, then ``ros2 topic echo``: the answer is still there."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from geometry_msgs.msg import PoseArray
    positions, quaternions = poses_from_mapping(read_yaml(config_path('example_poses.yaml')))
    with _graph(tmp_path, planner=NO_SERVO) as (node, spin, _):
        publisher = node.create_publisher(PoseArray, '/jerk_planner/waypoints', 10)
        _, plans = _listen(node)
        _publish_until_planned(spin, publisher, pose_request(positions, quaternions), plans)
        statuses = _latched(node, '/jerk_planner/status', DiagnosticStatus)
        assert wait_until(lambda: statuses, WAIT, spin), 'no status latched'
        assert statuses[-1].name == 'jerk_planner: plan'
        # 0.08 s: five poses 20 ms apart (0.1 s when a repeated request took over from
        # the first one's plan).
        assert statuses[-1].message.startswith('extended T from 0.'), statuses[-1].message
        # The message and the values give the same peak ratios.
        values = {kv.key: float(kv.value) for kv in statuses[-1].values
                  if kv.key.startswith('peak_ratio.')}
        said = statuses[-1].message.split('peak ratios ')[1]
        for kind in ('velocity', 'acceleration', 'jerk'):
            assert f'{kind[0]} {values[f"peak_ratio.{kind}"]:.3f}' in said, (said, values)


def _trigger(node, spin):
    from std_srvs.srv import Trigger
    return _call(node, spin, Trigger, '/jerk_planner/replan', Trigger.Request())


def _set(node, spin, target, **values):
    from rcl_interfaces.msg import Parameter
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter as Value
    parameters = [Parameter(name=name, value=Value(name, value=value).get_parameter_value())
                  for name, value in values.items()]
    results = _call(node, spin, SetParameters, f'{target}/set_parameters',
                    SetParameters.Request(parameters=parameters)).results
    assert all(r.successful for r in results), [r.reason for r in results]


def test_replan_takes_the_current_parameters_and_the_last_valid_request(tmp_path):
    from geometry_msgs.msg import PoseArray
    positions, quaternions = poses_from_mapping(read_yaml(config_path('example_poses.yaml')))
    with _graph(tmp_path, planner=NO_SERVO) as (node, spin, _):
        messages, plans = _listen(node)
        publisher = node.create_publisher(PoseArray, '/jerk_planner/waypoints', 10)
        _publish_until_planned(spin, publisher, pose_request(positions, quaternions), plans)
        assert plans[-1].points[-1].time_from_start.sec == 0  # 0.08 s, extended
        # A request refused only once planned: after the plan has ended, one pose where
        # the command already ends.
        last = plans[-1].points[-1].positions
        end = (plans[-1].header.stamp.sec + plans[-1].points[-1].time_from_start.sec) * 10**9 + (
            plans[-1].header.stamp.nanosec + plans[-1].points[-1].time_from_start.nanosec)
        clock = node.get_clock()
        assert wait_until(lambda: clock.now().nanoseconds > end + 50_000_000, WAIT, spin)
        answers = len(messages)
        publisher.publish(pose_request(positions[-1:], quaternions[-1:]))
        assert wait_until(lambda: any('nothing to plan' in m for m in messages[answers:]),
                          WAIT, spin)
        _set(node, spin, '/jerk_planner', instruction_cycle=0.0, execution_time=2.0)
        answer = _trigger(node, spin)
        assert answer.success, answer.message
        assert wait_until(lambda: len(plans) > 1, WAIT, spin)
        duration = plans[-1].points[-1].time_from_start
        assert (duration.sec, duration.nanosec) == (2, 0)
        np.testing.assert_allclose(plans[-1].points[0].positions, last, atol=1e-12)


def test_a_servo_restarted_from_its_dump_writes_a_new_bag(tmp_path):
    import sys
    servo = ('-p', f'output_dir:={tmp_path}')
    with _graph(tmp_path, planner=None, servo=servo) as (node, spin, processes):
        dumped = _all_parameters(node, spin, '/mock_servo')
    first = sorted(p for p in tmp_path.iterdir() if (p / 'metadata.yaml').exists())
    assert dumped['bag_name'] == '' and len(first) == 1
    dump = _dump(dumped, '/mock_servo', tmp_path / 'servo_dump.yaml')
    restart = ('--params-file', str(dump))
    with _graph(tmp_path, planner=None, servo=restart) as (node, spin, processes):
        assert _all_parameters(node, spin, '/mock_servo')['output_dir'] == str(tmp_path)
        assert processes[0].poll() is None
    assert len([p for p in tmp_path.iterdir() if (p / 'metadata.yaml').exists()]) == 2
    # An explicit bag_name that exists, or one outside output_dir: one line, exit 2.
    env = isolated_environment(tmp_path / 'ros_log_refused', _domain())
    for name, reason in ((first[0].name, 'cannot create the bag directory (File exists)'),
                         ('../elsewhere', 'must name a folder inside output_dir')):
        done = subprocess.run([sys.executable, '-m', 'jerk_planner.ros.mock_servo_node',
                               '--ros-args', *servo, '-p', f'bag_name:={name}'], env=env,
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 2, done.stderr
        assert done.stderr.startswith('mock_servo: invalid parameters: ') and reason in (
            done.stderr) and 'Traceback' not in done.stderr, done.stderr


def test_a_servo_started_after_a_plan_ended_does_not_execute_it(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from trajectory_msgs.msg import JointTrajectory
    domain = _domain()
    with _graph(tmp_path, planner=NO_SERVO, domain=domain) as (node, spin, _):
        _, plans = _listen(node)
        publisher = node.create_publisher(JointTrajectory, '/jerk_planner/joint_waypoints', 10)
        _publish_until_planned(spin, publisher, joint_request(
            NAMES, np.array([[0.0] * 6, [0.002] * 6]), 0.3), plans)
        end = (plans[-1].header.stamp.sec + 1) * 10**9 + plans[-1].header.stamp.nanosec
        clock = node.get_clock()
        assert wait_until(lambda: clock.now().nanoseconds > end, WAIT, spin)
        env = isolated_environment(tmp_path / 'ros_log_late', domain)
        servo = start_node('ros.mock_servo_node', ['-p', f'output_dir:={tmp_path}'], env,
                           tmp_path / 'late_servo.log')
        try:
            statuses = []
            node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: statuses.extend(
                s for s in m.status if s.name == 'mock_servo: execution'), 10)
            log = tmp_path / 'late_servo.log'
            assert wait_until(lambda: 'ignored a trajectory that ended' in log.read_text(),
                              WAIT, spin), log.read_text()
            seen = len(statuses)
            assert wait_until(lambda: len(statuses) > seen, WAIT, spin)
        finally:
            stop_node(servo)
    values = {kv.key: kv.value for kv in statuses[-1].values}
    assert values['trajectories_received'] == '0' and statuses[-1].message == 'idle'


def test_a_real_drives_joint_states_name_the_mismatch_and_count_noise_as_rest(tmp_path):
    """A driver's JointState: other names are reported; velocity noise is not motion."""
    from geometry_msgs.msg import PoseArray
    from sensor_msgs.msg import JointState
    geometry = load_platform(PARAMS)
    held = strokes(geometry, geometry.home_position, np.array([0, 0, 0, 1.0]))[0] + 0.001
    planner = ('--params-file', PARAMS, '-p', 'state_topic:=/drive/joint_states', '-p',
               "servo_trajectory_topic:=''")
    with _graph(tmp_path, planner=planner) as (node, spin, processes):
        messages, plans = _listen(node)
        states = node.create_publisher(JointState, '/drive/joint_states', 10)
        publisher = node.create_publisher(PoseArray, '/jerk_planner/waypoints', 10)
        home = pose_request(geometry.home_position[None, :], np.array([[0, 0, 0, 1.0]]))

        def drive(names, velocity):
            state = JointState(name=names, position=held.tolist(), velocity=[velocity] * 6)
            state.header.stamp = node.get_clock().now().to_msg()
            states.publish(state)

        def answer(expected):
            for _ in range(20):
                drive(*expected[0])
                publisher.publish(home)
                if wait_until(lambda: any(expected[1](m) for m in messages), 1.0, spin):
                    return
            raise AssertionError(messages[-3:])
        answer(((['joint_a'] + NAMES[1:], 0.0),
                lambda m: "lack ['leg_1']" in m and 'send the start' in m))
        assert not plans
        answer(((NAMES, 1e-4), lambda m: m.startswith(('fixed_time', 'extended'))))
        assert wait_until(lambda: plans, WAIT, spin)
    np.testing.assert_allclose(plans[-1].points[0].positions, held, atol=1e-12)
    np.testing.assert_allclose(plans[-1].points[0].velocities, 0.0, atol=1e-12)


def _roll_poses(degrees):
    """Return a PoseArray rolling about x at the home position, a pose per angle (deg)."""
    return roll_request(load_platform(PARAMS), degrees)


def _duration(plan):
    end = plan.points[-1].time_from_start
    return end.sec + end.nanosec * 1e-9


def test_a_newer_request_preempts_a_long_solve(tmp_path):
    """2000 poses (planned in 498 parts, seconds), then 4: the 4 are planned at once."""
    from geometry_msgs.msg import PoseArray
    with _graph(tmp_path, planner=NO_SERVO) as (node, spin, _):
        publisher = node.create_publisher(PoseArray, '/jerk_planner/waypoints', 10)
        messages, plans = _listen(node)
        _publish_until_planned(spin, publisher, _roll_poses(np.linspace(0.5, 2.0, 4)), plans)
        publisher.publish(_roll_poses(3 * np.sin(np.linspace(0, 20 * np.pi, 2000))))
        # Acknowledged when handed to the planning thread, which is waiting for it.
        assert wait_until(lambda: 'accepted 2000 waypoints from waypoints' in messages,
                          WAIT, spin), messages
        publisher.publish(_roll_poses(np.linspace(1.5, 0.0, 4)))
        assert wait_until(lambda: len(plans) >= 2, WAIT, spin), messages
        # The long request's plan would be 40 s; it was stopped, never published.
        assert _duration(plans[1]) < 2.0, messages
        spin(1.0)
        assert len(plans) == 2 and not any('40' in m.split(',')[0] for m in messages
                                           if m.startswith('fixed_time')), messages


def test_the_first_lead_covers_the_longest_of_the_last_solves_of_a_size():
    import collections
    from jerk_planner.core.planner_settings import PlannerSettings
    from jerk_planner.core.poses import ros_parameters
    from jerk_planner.ros.planner_node import _first_lead, RECENT_SOLVES
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(
        config_path('stewart_platform.yaml'))))
    recent = collections.deque(maxlen=RECENT_SOLVES)
    assert _first_lead(settings, recent) == settings.replan_lead_time
    recent.append(0.3)
    for _ in range(RECENT_SOLVES - 1):
        recent.append(0.01)
        assert _first_lead(settings, recent) == pytest.approx(
            settings.replan_lead_time + 0.6)
    recent.append(0.01)
    assert _first_lead(settings, recent) == settings.replan_lead_time


def test_a_plan_takes_over_where_the_transport_margin_is_left():
    from jerk_planner.core.planner_settings import PlannerSettings
    from jerk_planner.core.problem import ProblemError
    from jerk_planner.ros.planner_node import _in_time
    settings = PlannerSettings.from_parameters({})
    assert settings.transport_margin == 0.01 and settings.replan_lead_time == 0.1
    now = 10**12
    # 20 ms left of a 100 ms lead: in time (with half the lead as the margin, planned again).
    assert _in_time(settings, now + 20_000_000, now)
    assert not _in_time(settings, now + 5_000_000, now)
    assert not _in_time(settings, now - 1, now)
    with pytest.raises(ProblemError, match=r'^transport_margin: 0.1 s is not below '
                                           r'replan_lead_time 0.1 s'):
        PlannerSettings.from_parameters({'transport_margin': 0.1})


def test_a_request_as_slow_as_the_last_of_its_size_is_solved_once(tmp_path):
    """
    A solve longer than half the lead is redone with a longer lead, unless foreseen.

    Two requests of as many poses go first: the lead foresees the longest of the last
    solves, and a second one makes the test depend less on one solve's wall time. Then a
    request of a size not solved before outruns its lead, and is planned again.
    """
    import re
    from geometry_msgs.msg import PoseArray
    with _graph(tmp_path, planner=NO_SERVO) as (node, spin, _):
        publisher = node.create_publisher(PoseArray, '/jerk_planner/waypoints', 10)
        messages, plans = _listen(node)
        path = 2.0 * np.sin(np.linspace(0, 4 * np.pi, 300))
        _publish_until_planned(spin, publisher, _roll_poses(path), plans)
        for count, scale in ((2, -1.0), (3, 0.75)):
            publisher.publish(_roll_poses(scale * path))
            assert wait_until(lambda: len(plans) >= count, WAIT, spin), messages
        log = next(tmp_path.glob('planner_*.log'))
        pattern = (r'published \(waypoints\) ([0-9.]+) ms after the request arrived '
                   r'\(solved in ([0-9.]+) ms')
        assert wait_until(lambda: len(re.findall(pattern, log.read_text())) >= 3, WAIT,
                          spin), log.read_text()
        published, solved = map(float, re.findall(pattern, log.read_text())[-1])
        # Solved twice, it would be published after about twice its solve.
        assert solved > 50 and published < 1.5 * solved, log.read_text()
        assert 'planning again' not in log.read_text(), log.read_text()
        # A request of a size not solved before, taking over the running plan, outruns its
        # lead: it is planned again, and the log says so. The running plan must have begun
        # (its lead was foreseen, seconds long): before that, the takeover is its start.
        begins = plans[-1].header.stamp.sec * 10**9 + plans[-1].header.stamp.nanosec
        clock = node.get_clock()
        assert wait_until(lambda: clock.now().nanoseconds > begins + 100_000_000, WAIT, spin)
        publisher.publish(_roll_poses(np.sin(np.linspace(0, 4 * np.pi, 310))))
        assert wait_until(lambda: len(plans) >= 4, WAIT, spin), (messages, log.read_text())
        assert re.search(r'planning again \(waypoints, 310 waypoints\) with a lead of \d+ '
                         r'ms: the solve took [0-9.]+ ms', log.read_text()), log.read_text()


def test_the_node_answers_while_a_replan_is_planned(tmp_path):
    """A replan awaits its plan; meanwhile parameters and requests are still served."""
    from geometry_msgs.msg import PoseArray
    from rcl_interfaces.srv import GetParameters
    from std_srvs.srv import Trigger
    with _graph(tmp_path, planner=NO_SERVO) as (node, spin, _):
        publisher = node.create_publisher(PoseArray, '/jerk_planner/waypoints', 10)
        messages, plans = _listen(node)
        # 400 poses: about a second to plan in parts, the replan as long.
        _publish_until_planned(spin, publisher,
                               _roll_poses(2 * np.sin(np.linspace(0, 4 * np.pi, 400))), plans)
        replan = node.create_client(Trigger, '/jerk_planner/replan')
        parameters = node.create_client(GetParameters, '/jerk_planner/get_parameters')
        assert wait_until(lambda: replan.service_is_ready() and parameters.service_is_ready(),
                          WAIT, spin)
        replanned = replan.call_async(Trigger.Request())
        assert wait_until(lambda: 'accepted 400 waypoints from replan' in messages, WAIT,
                          spin), messages
        answered = parameters.call_async(GetParameters.Request(names=['execution_time']))
        assert wait_until(lambda: answered.done() or replanned.done(), WAIT, spin)
        assert answered.done() and not replanned.done(), 'GetParameters waited for the replan'
        assert wait_until(replanned.done, WAIT, spin) and replanned.result().success


def _processes_mentioning(text: str) -> list:
    """Return the command lines of this machine's processes that contain ``text``."""
    found = []
    for entry in os.listdir('/proc'):
        try:
            with open(f'/proc/{entry}/cmdline', 'rb') as cmdline:
                command = cmdline.read().replace(b'\0', b' ').decode(errors='replace')
        except OSError:
            continue
        if text in command:
            found.append(command)
    return found


def test_the_planner_compiles_in_the_background_and_stops_its_compiler_when_it_stops(
        tmp_path, monkeypatch):
    """A first start with an empty solver cache: it plans meanwhile, and leaves nothing."""
    from geometry_msgs.msg import PoseArray
    cache, scratch = tmp_path / 'solver_cache', tmp_path / 'tmp'
    scratch.mkdir()
    monkeypatch.setenv('JERK_PLANNER_CACHE', str(cache))
    monkeypatch.setenv('TMPDIR', str(scratch))
    with _graph(tmp_path, planner=NO_SERVO) as (node, spin, _):
        assert wait_until(lambda: list(tmp_path.glob('planner_*.log')), WAIT, spin)
        log = next(tmp_path.glob('planner_*.log'))
        assert wait_until(lambda: 'compiling the dense SQP for 3 intervals' in log.read_text(),
                          WAIT, spin), log.read_text()
        publisher = node.create_publisher(PoseArray, '/jerk_planner/waypoints', 10)
        messages, plans = _listen(node)
        _publish_until_planned(spin, publisher, _roll_poses(np.linspace(0.5, 2.0, 4)), plans)
        assert wait_until(lambda: 'compiling the dense SQP for 4 intervals' in log.read_text(),
                          WAIT, spin), log.read_text()
    assert [path.name.split('-')[0] for path in cache.iterdir()] == ['dense_sqp_3x6']
    assert not any(scratch.iterdir()) and not _processes_mentioning(str(scratch))

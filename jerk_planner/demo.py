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
The main job (``make demo``): the planner and the mock servo as two processes over DDS.

Sends the paper's Stewart case (Table V strokes, T = 150 ms, so the planner extends T to the
minimum feasible) as joint waypoints, then the paper's roll experiment (10 deg sin(pi t),
two periods at the 20 ms instruction cycle) as poses; waits for the servo to finish each,
stops both nodes with SIGINT, reads the bag back and prints a summary.
"""

from pathlib import Path
import time

import numpy as np

from .codec.cdr import decode_joint_trajectory
from .config_files import config_path
from .core.poses import load_platform, roll_trajectory
from .core.problem_file import load_problem
from .processes import isolated_environment, start_node, stop_node, this_process_in, wait_until

DISCOVERY_TIMEOUT = 15.0
#: The servo period of the demo's configuration, ns.
SERVO_PERIOD_NS = 1_000_000


class DemoError(Exception):
    """The demo failed; the message says at which step."""


class Client:
    """
    The demo's own node: publishes requests, follows the servo's status.

    With ``decode_plans`` it also keeps every plan as a message object (decoding a 4,000
    point plan takes tens of ms in rclpy; a latency measurement must not wait behind it).
    """

    def __init__(self, decode_plans=True):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseArray
        from nav_msgs.msg import Path
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from trajectory_msgs.msg import JointTrajectory
        self.rclpy = rclpy
        rclpy.init()
        self.node = rclpy.create_node('jerk_planner_demo')
        self.joints = self.node.create_publisher(JointTrajectory, '/jerk_planner/joint_waypoints',
                                                 10)
        self.poses = self.node.create_publisher(PoseArray, '/jerk_planner/waypoints', 10)
        self.path = self.node.create_publisher(Path, '/jerk_planner/path', 10)
        # Latched like the publisher, but deep: a stream publishes a plan every cycle, and
        # a depth of 1 would drop plans whenever this node spins late.
        every_plan = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.plans = []
        #: Every plan received as arrays (DecodedTrajectory), its header stamp and its end
        #: (ns, at the demo's 1 ms servo period), read from its bytes: cheap enough for a
        #: client that streams poses on time.
        self.decoded_plans = []
        self.plan_stamps = []
        self.plan_ends = []
        self.node.create_subscription(JointTrajectory, '/jerk_planner/joint_trajectory',
                                      self._on_plan_bytes, every_plan, raw=True)
        self.servo = {}
        self.planner_messages = []
        #: When the planner sent each of them, ns on the ROS clock.
        self.planner_message_stamps = []
        self.acknowledgements = 0
        if decode_plans:
            self.node.create_subscription(JointTrajectory, '/jerk_planner/joint_trajectory',
                                          lambda m: self.plans.append(m), every_plan)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 50)

    def _on_plan_bytes(self, data):
        plan = decode_joint_trajectory(data)
        self.decoded_plans.append(plan)
        self.plan_stamps.append(plan.stamp_ns)
        self.plan_ends.append(plan.stamp_ns + (plan.positions.shape[0] - 1) * SERVO_PERIOD_NS)

    def _on_diagnostics(self, message):
        for status in message.status:
            values = {kv.key: kv.value for kv in status.values}
            if status.name == 'mock_servo: execution':
                self.servo = {'state': status.message, **values}
            elif status.name == 'jerk_planner: plan':
                self.planner_messages.append(status.message)
                self.planner_message_stamps.append(
                    message.header.stamp.sec * 10**9 + message.header.stamp.nanosec)
            elif status.name == 'jerk_planner: request':
                self.acknowledgements += 1

    def spin(self, seconds):
        self.rclpy.spin_once(self.node, timeout_sec=seconds)

    def wait(self, predicate, timeout, what):
        if not wait_until(predicate, timeout, self.spin):
            raise DemoError(f'timed out after {timeout:g} s waiting for {what}')

    def close(self):
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def joint_request(names, waypoints, duration):
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from .ros.messages import duration_message
    message = JointTrajectory(joint_names=list(names))
    message.header.frame_id = 'base_link'
    message.points = [JointTrajectoryPoint(positions=row.tolist()) for row in waypoints]
    message.points[-1].time_from_start = duration_message(int(round(duration * 1e9)))
    return message


def timed_joint_request(names, waypoints, times):
    """Build a JointTrajectory whose every point has its nominal time_from_start (s)."""
    from .ros.messages import duration_message
    message = joint_request(names, waypoints, times[-1])
    for point, seconds in zip(message.points, times):
        point.time_from_start = duration_message(int(round(seconds * 1e9)))
    return message


def path_request(positions, quaternions, times, frame_id='base_link'):
    """Build a nav_msgs/Path whose pose stamps are ``times`` (s) after its header stamp 0."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    message = Path()
    message.header.frame_id = frame_id
    for pose, seconds in zip(pose_request(positions, quaternions).poses, times):
        stamped = PoseStamped(pose=pose)
        stamped.header.frame_id = frame_id
        nanoseconds = int(round(seconds * 1e9))
        stamped.header.stamp.sec, stamped.header.stamp.nanosec = divmod(nanoseconds, 10**9)
        message.poses.append(stamped)
    return message


def pose_request(positions, quaternions):
    from geometry_msgs.msg import Pose, PoseArray
    message = PoseArray()
    message.header.frame_id = 'base_link'
    for p, q in zip(positions, quaternions):
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = (float(v) for v in p)
        (pose.orientation.x, pose.orientation.y, pose.orientation.z,
         pose.orientation.w) = (float(v) for v in q)
        message.poses.append(pose)
    return message


def stream_pose(position, quaternion, stamp_ns=0, frame_id='base_link'):
    """Build one geometry_msgs/PoseStamped of a pose stream (stamp 0: timed on arrival)."""
    from geometry_msgs.msg import PoseStamped
    message = PoseStamped()
    message.header.frame_id = frame_id
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(int(stamp_ns), 10**9)
    message.pose = pose_request(np.asarray(position)[None, :],
                                np.asarray(quaternion)[None, :]).poses[0]
    return message


def stream_poses(client, publisher, messages, cycle):
    """
    Publish ``messages`` one every ``cycle`` s (None: skip that cycle), spinning between.

    Returns the ROS time (ns) at which each was published, None for a skipped one. The
    cyclic garbage collector is paused meanwhile: in a large process (a test run) one full
    collection held the publisher for 330 ms, which ends a stream.
    """
    import gc
    clock = client.node.get_clock()
    sent = []
    collecting = gc.isenabled()
    gc.disable()
    try:
        started = time.monotonic()
        for index, message in enumerate(messages):
            sent.append(None if message is None else clock.now().nanoseconds)
            if message is not None:
                publisher.publish(message)
            deadline = started + cycle * (index + 1)
            while time.monotonic() < deadline:
                client.spin(max(deadline - time.monotonic(), 0.0))
    finally:
        if collecting:
            gc.enable()
    return sent


def roll_request(geometry, degrees):
    """Build a PoseArray at the home position rolled about x by each of ``degrees``."""
    from scipy.spatial.transform import Rotation
    quaternions = Rotation.from_euler('x', np.radians(degrees)[:, None]).as_quat()
    return pose_request(np.tile(geometry.home_position, (len(degrees), 1)), quaternions)


def roll_stream(geometry, start_deg, end_deg, count):
    """Build a pose stream rolling about x from ``start_deg`` to ``end_deg`` (smoothstep)."""
    from scipy.spatial.transform import Rotation
    s = np.linspace(0, 1, count)
    roll = np.radians(start_deg + (end_deg - start_deg) * (10 * s**3 - 15 * s**4 + 6 * s**5))
    return [stream_pose(geometry.home_position, q)
            for q in Rotation.from_euler('x', roll[:, None]).as_quat()]


def wait_for_stream_end(client, messages_before, timeout=30.0):
    """
    Wait until a stream has ended and its command has been executed.

    The planner says so after the stream's last pose: the plan of its stop at rest (a
    ``min_time`` plan), or that the command already ends there at rest;
    ``messages_before`` is the count of the planner's messages before the stream.
    """
    clock = client.node.get_clock()
    client.wait(lambda: any(m.startswith(('min_time', 'pose_stream: ended'))
                            for m in client.planner_messages[messages_before:])
                and clock.now().nanoseconds > client.plan_ends[-1], timeout,
                "the stream's end at rest")


def published_on_time(plan_stamps, sent, lead, since=0):
    """
    Share of the poses sent from index ``since`` on whose horizon plan was published.

    A horizon plan takes over ``lead`` s after its pose arrives, so the plans counted are
    those that take over from half a lead after pose ``since`` was sent to a lead and
    10 ms after the last one (the stop at rest comes three cycles later). Poses not sent
    (None) are not counted.
    """
    times = [t for t in sent[since:] if t is not None]
    stamps = np.asarray(plan_stamps)
    lead_ns = lead * 1e9
    counted = np.sum((stamps > times[0] + lead_ns / 2) & (stamps <= times[-1] + lead_ns + 1e7))
    return min(float(counted) / len(times), 1.0)


def send_until_acknowledged(client, publisher, message, timeout=DISCOVERY_TIMEOUT):
    """
    Publish a request until the planner acknowledges it on /diagnostics.

    Right after discovery, the publisher may already see the subscriber while the
    subscriber does not yet see the publisher, and a reliable but volatile message can
    then be lost; the planner acknowledges every request at once (or rejects it), so
    silence means: send again. The wait doubles from 2 s after each send: on a loaded
    machine an acknowledgement can come later than 2 s, and a request sent twice is
    planned twice.
    """
    client.wait(lambda: publisher.get_subscription_count() > 0, timeout,
                f'the planner to subscribe to {publisher.topic_name}')
    answers = client.acknowledgements + len(client.planner_messages)
    deadline = time.monotonic() + timeout
    wait = 2.0
    while time.monotonic() < deadline:
        publisher.publish(message)
        if wait_until(lambda: client.acknowledgements + len(client.planner_messages) > answers,
                      min(wait, max(deadline - time.monotonic(), 0.0)), client.spin):
            return
        wait *= 2
    raise DemoError(f'the planner did not answer a request on {publisher.topic_name} '
                    f'within {timeout:g} s')


def _execute(client, publisher, message, what, plans_before, timeout):
    answers = len(client.planner_messages)
    send_until_acknowledged(client, publisher, message, timeout)
    client.wait(lambda: len(client.planner_messages) > answers, timeout,
                f"the planner's answer to {what}")
    client.wait(lambda: len(client.plans) > plans_before, timeout,
                f'the plan of {what} (planner said: {client.planner_messages[-1:]})')
    received = plans_before + 1
    client.wait(lambda: int(client.servo.get('trajectories_received', 0)) >= received
                and client.servo.get('state') == 'idle', timeout,
                f'the servo to execute {what}')
    print(f'  {what}: planned and executed ({client.planner_messages[-1]})')


def run(out_dir) -> Path:
    """Run the demo; return the bag directory. Raises DemoError on any failure."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    env = isolated_environment(out_dir / 'ros_log')
    print(f'ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]}, discovery on localhost only')
    with this_process_in(env):  # this process's own client joins the same domain
        return _run_nodes(out_dir, env)


def _run_nodes(out_dir, env):
    params = str(config_path('stewart_platform.yaml'))
    planner = start_node('ros.planner_node', ['--params-file', params], env,
                         out_dir / 'planner.log')
    servo = start_node('ros.mock_servo_node', ['-p', f'output_dir:={out_dir}', '-p',
                                               'bag_name:=servo_bag'], env, out_dir / 'servo.log')
    client = None
    try:
        client = Client()
        geometry = load_platform(params)
        _, positions, quaternions = roll_trajectory(geometry)
        _execute(client, client.poses, pose_request(positions, quaternions),
                 'the 10 deg sin(pi t) roll (201 poses at 20 ms)', 0, 180.0)
        case_b = load_problem(config_path('stewart_paper.yaml'))
        _execute(client, client.joints,
                 joint_request(case_b.joint_names, case_b.waypoints / 1000.0,
                               case_b.execution_time),
                 "the paper's Stewart case (Table V, T = 150 ms requested)", 1, 120.0)
    finally:
        if client is not None:
            client.close()
        codes = (stop_node(planner), stop_node(servo))
    if any(code not in (0, -2) for code in codes):
        raise DemoError(f'a node exited with {codes}; see {out_dir}/*.log')
    return out_dir / 'servo_bag'


def summary(bag_dir, params) -> str:
    """Tracking error and peaks of a servo bag, in mm and degrees."""
    from .bags.bag_analysis import analyze_bag
    return analyze_bag(bag_dir, load_platform(params)).text()


def main(out_dir='runs/demo') -> int:
    from datetime import datetime, timezone
    out = Path(out_dir) / datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    try:
        bag = run(out)
    except DemoError as error:
        print(f'demo failed: {error}')
        return 1
    print(f'\nbag: {bag}')
    print(summary(bag, config_path('stewart_platform.yaml')))
    return 0

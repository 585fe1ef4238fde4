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
The ``planner`` node (node name ``jerk_planner``): waypoints in, jerk-optimal trajectory out.

Subscribes ``~/waypoints`` (geometry_msgs/PoseArray, platform poses in ``frame_id``),
``~/path`` (nav_msgs/Path, poses whose stamps give their nominal times),
``~/joint_waypoints`` (trajectory_msgs/JointTrajectory, positions with optional
time_from_start, joints matched by name) and ``~/pose_stream``
(geometry_msgs/PoseStamped, one pose every ``instruction_cycle``, planned over a receding
horizon). Publishes ``~/joint_trajectory`` (every servo period) and ``~/knot_trajectory``
(the knots) with RELIABLE + TRANSIENT_LOCAL QoS, depth 1, and ``/diagnostics``; serves
``~/replan`` (std_srvs/Trigger). Planning runs on a worker thread, the newest request
first, so parameter and replan services stay responsive.
"""

import array
import collections
from dataclasses import dataclass, field, replace
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import Path
import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from .messages import diagnostic_status, NANOSECONDS, sampled_trajectory_from_cdr
from .. import thread_policy
from ..codec.cdr import encode_joint_trajectory
from ..codec.waypoint_messages import (joint_waypoints_from_message, path_from_message,
                                       pose_arrays, poses_from_message)
from ..core.planner import compile_solvers, prepare_solvers
from ..core.planner_settings import DEFAULTS, DESCRIPTIONS, PlannerSettings, RANGES, READ_ONLY
from ..core.poses import PLATFORM_DESCRIPTIONS, PLATFORM_KEYS
from ..core.problem import Mode, ProblemError
from ..core.request import check_request, check_strokes, MotionState, NothingToPlan, plan_request
from ..core.solvers.sqp import Preempted, SolverOptions
from ..core.stewart import check_reachable, KinematicsError
from ..core.streaming import (horizon_problem, keeps_catching_up, newest_time, plan_horizon,
                              STREAM_OPTIONS, with_stop)
from ..tables import count_range

LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: A subscription to ``~/joint_trajectory`` (published :data:`LATCHED`, so a late subscriber
#: gets the newest plan only): every plan must reach the servo, since each one continues
#: from the one before it at its start. With depth 1 a plan published 6 ms after the one
#: before (a stream of replans) was overwritten before the servo took it, and the command
#: jumped by 0.6 m/s^2 where the next one took over.
TRAJECTORY_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
MAX_PLANNING_ATTEMPTS = 4
#: Problem sizes whose solvers are built at start-up (6 joints: 0.16 s with the dense SQP's
#: libraries in the solver cache, 0.6 s without): requests of 1-6 poses from a moving
#: start (a via point more). They are built before the node subscribes: built on the
#: planning thread, they held up a request sent at once (0.29 s).
#: Their dense SQP is then compiled in the background where the solver cache lacks it.
PREPARED_INTERVALS = range(3, 9)
#: How long a replan service call waits for its plan, s.
REPLAN_TIMEOUT = 60.0
#: The planning thread holds the GIL for up to this long (s) before the executor's thread
#: gets it; Python's default (5 ms) delayed message callbacks by tens of milliseconds.
GIL_SWITCH_INTERVAL = 0.0005
#: A newer request stops the solve in progress (not a stream horizon's: its takeover is its
#: deadline) at once, unless that solve began by stopping another: then only once it has
#: run this long, s. So at least every other solve ends, and a flood of requests faster
#: than their solves (200 a second) still gets plans published, where with every solve
#: stopped at once none was.
PREEMPT_AFTER = 0.1
#: A stream plan's solver stops this long (s) before its takeover, to leave time to publish.
PUBLISH_MARGIN = 0.01
#: What _plan_stream returns for messages when the running catch-up plan is kept.
KEEP_RUNNING = object()
#: A stream plan must be ready this long (s) before its takeover, or it is dropped: one
#: that reaches the servo after its start is joined part-way, and even 1 ms late that
#: makes a jerk of up to twice the limit at the switch (measured in the servo's bag).
TRANSPORT_MARGIN = 0.005
#: A stream pose stamped further than this (s) from the node's clock is refused: the
#: stream goes on, where a stamp 1e8 s ahead had ended it (every later pose came "before"
#: it).
STREAM_STAMP_SLACK = 1.0
#: A first waypoint this close to the servo's reported position (m) is taken as its start.
SERVO_STATE_SNAP = 1e-6
#: A servo state whose every velocity is below this share of its joint's velocity limit
#: counts as at rest.
REST_SHARE = 0.01
#: How long after start-up (s) the first plan waits to discover the servo's joint-state
#: publisher: DDS discovery on localhost takes up to 2-3 s, and 3 s was missed on a loaded
#: machine.
STATE_DISCOVERY_TIME = 10.0
#: After that, how long (s) a read of the servo's state may wait for a fresh one.
STATE_READ_TIME = 0.05
#: How long (s) a first read waits for a joint state once the servo's state publisher is
#: discovered.
DISCOVERED_WAIT = 0.5
ARRAY_KEYS = ('base_anchors', 'platform_anchors', 'home_position')


#: How many of the last solve times of requests of one size the first attempt's lead
#: covers (:meth:`PlannerNode._plan_in_time`); more leads later in the running plan after
#: one slow solve, for as many requests.
RECENT_SOLVES = 4


def _lead_after(settings, solve_time):
    """Return the lead (s) that leaves ``replan_lead_time`` and more after a solve this long."""
    return settings.replan_lead_time + 2 * solve_time


def _in_time(settings, stamp_ns, now_ns) -> bool:
    """Whether a plan ready at ``now_ns`` may take over at ``stamp_ns`` (transport_margin)."""
    return stamp_ns - now_ns >= settings.transport_margin * NANOSECONDS


def _first_lead(settings, recent_solves):
    """Return a request's first lead (s), from the last solve times (s) of its size."""
    longest = max(recent_solves, default=0.0)
    if longest > settings.replan_lead_time / 2:
        return _lead_after(settings, longest)
    return settings.replan_lead_time


@dataclass(frozen=True)
class _StreamWindow:
    """Arrival times (ns) of the strokes of a stream request."""

    arrivals_ns: np.ndarray


@dataclass(frozen=True)
class _Request:
    """Joint-space waypoints waiting for the worker, with the future of a replan call."""

    waypoints: np.ndarray
    duration: float | None
    source: str
    future: Future | None = None
    cycle: float = 0.0
    times: np.ndarray | None = None
    stream: _StreamWindow | None = None
    received: float = field(default_factory=time.monotonic)


@dataclass
class _Stream:
    """
    A running pose stream: its recent strokes and their times (ns).

    A pose's time is its header stamp; without one, one instruction cycle after the
    previous pose's, unless it arrived more than a cycle later than that (a slow producer:
    then one cycle before its arrival), so that delivery jitter below a cycle does not
    reach the timing. Each pose is due ``stream.horizon``
    cycles after its time.
    """

    points: list
    arrivals_ns: list
    last_received_ns: int


@dataclass(frozen=True)
class _Running:
    """The last published plan and its start time on the ROS clock."""

    plan: object
    stamp_ns: int


class _StateReader:
    """
    What the servo does, read only when asked (for the first plan's start).

    Its joint states (1 kHz) and the trajectory it executes (latched). Taking every joint
    state on the node's executor would cost the executor and, through the GIL, the
    planning thread, so the subscriptions live on a node of their own that only the
    planning thread spins, and are closed after use. A read waits for the servo's state
    publisher up to :data:`STATE_DISCOVERY_TIME` after the reader's start (DDS discovery),
    so a planner restarted beside a running servo starts from where it is.
    """

    def __init__(self, context, state_topic, trajectory_topic, callback, joint_names,
                 period_ns):
        # A leading underscore hides the helper node from `ros2 node list`.
        self.node = rclpy.create_node('_jerk_planner_servo_state', context=context)
        self.trajectory = None
        self.state_topic = state_topic
        self.trajectory_topic = trajectory_topic
        if trajectory_topic:
            self.node.create_subscription(JointTrajectory, trajectory_topic,
                                          self._on_trajectory, LATCHED, raw=True)
        self.node.create_subscription(JointState, state_topic, self._on_state, 1, raw=True)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.callback = callback
        self.joint_names = joint_names
        self.period_ns = period_ns
        self.states_taken = 0
        self.waits_until = time.monotonic() + STATE_DISCOVERY_TIME
        self.discovered_at = None

    def _on_state(self, data):
        self.states_taken += 1
        self.callback(data)

    def _on_trajectory(self, data):
        self.trajectory = sampled_trajectory_from_cdr(data, self.period_ns, self.joint_names)

    def read(self, moving):
        """
        Take the newest joint state and the newest trajectory received.

        Spins until a joint state newer than the last read is taken and, while
        ``moving()`` says the servo moves, the trajectory it executes, for
        :data:`STATE_READ_TIME`, or longer in the first :data:`STATE_DISCOVERY_TIME` after
        the reader's start: for the trajectory all that time (a latched 20 s plan, 20,001
        points, had not arrived 0.5 s after the state publisher's discovery), for a state until
        :data:`DISCOVERED_WAIT` after its publisher was discovered. So a servo that is
        discovered but publishes no state (the mock servo before its first trajectory) is
        not waited for long: waiting for its state made the first plan 6-10 s late. Past
        those times, a servo that has published no state, or none discovered, is not
        waited for at all (every horizon of a first stream would lose the wait).
        """
        taken = self.states_taken
        deadline = time.monotonic() + STATE_READ_TIME
        while self.states_taken == taken or (self.trajectory is None and self.trajectory_topic
                                             and moving()):
            now = time.monotonic()
            if self.discovered_at is None and self.node.count_publishers(self.state_topic):
                self.discovered_at = now
            if self.trajectory is None and self.trajectory_topic and moving():
                give_up = max(deadline, self.waits_until)
            elif self.discovered_at is None:
                give_up = self.waits_until
            elif self.states_taken == 0:
                give_up = self.discovered_at + DISCOVERED_WAIT
            else:
                give_up = deadline
            if now >= give_up:
                return
            self.executor.spin_once(timeout_sec=min(give_up - now, STATE_READ_TIME))

    def command_from(self, earliest_ns):
        """Return the servo's command at its first step not before ``earliest_ns``, or None."""
        if self.trajectory is None:
            return None
        return self.trajectory.first_step_from(earliest_ns)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()


class PlannerNode(Node):
    """Translate messages and parameters; all planning is in :mod:`jerk_planner.core`."""

    def __init__(self):
        super().__init__('jerk_planner')
        self._declare_parameters()
        self.settings = PlannerSettings.from_parameters(self._parameter_values())
        self.add_on_set_parameters_callback(self._on_set_parameters)
        started = time.monotonic()
        prepare_solvers(len(self.settings.joint_names), PREPARED_INTERVALS)
        self.get_logger().info(f'solvers for {PREPARED_INTERVALS.start}-'
                               f'{PREPARED_INTERVALS.stop - 1} intervals built in '
                               f'{time.monotonic() - started:.2f} s')
        self.trajectory_publisher = self.create_publisher(
            JointTrajectory, '~/joint_trajectory', LATCHED)
        self.knot_publisher = self.create_publisher(JointTrajectory, '~/knot_trajectory',
                                                    LATCHED)
        self.diagnostics_publisher = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # The latest of those statuses, latched: a client that published a request and
        # listens only afterwards (`ros2 topic pub --once`, then `ros2 topic echo`) still
        # learns what became of it.
        self.status_publisher = self.create_publisher(DiagnosticStatus, '~/status', LATCHED)
        self.create_subscription(PoseArray, '~/waypoints', self._on_poses, 10)
        self.create_subscription(Path, '~/path', self._on_path, 10)
        self.create_subscription(PoseStamped, '~/pose_stream', self._on_stream_pose, 50)
        self._stream = None
        self.create_timer(0.01, self._check_stream_end)
        self._servo_state = None
        self._servo_state_problem = None
        self._state_reader = None
        state_topic = self.get_parameter('state_topic').value
        if state_topic:
            self._state_reader = _StateReader(
                self.context, state_topic, self.get_parameter('servo_trajectory_topic').value,
                self._on_servo_state, self.settings.joint_names,
                int(round(self.settings.servo_period * NANOSECONDS)))
        self.create_subscription(JointTrajectory, '~/joint_waypoints', self._on_joints, 10)
        # Its own group: the call awaits the planning thread, and an async callback keeps
        # its group busy until it returns, so in the node's default group every
        # subscription, timer and parameter service waited for each replan's plan
        # (GetParameters p99 357 ms under 200 requests a second with replans, 4.5 ms
        # without replans).
        self.create_service(Trigger, '~/replan', self._on_replan,
                            callback_group=ReentrantCallbackGroup())
        self._condition = threading.Condition()
        self._pending = None
        self._solving_since = 0.0
        self._protected = self._preempting = False
        self._last_request = None
        self._running = None
        self._solve_times = {}
        self._stopping = False
        self._worker = threading.Thread(target=self._work, name='planner', daemon=True)
        self._worker.start()
        self._compiler = threading.Thread(target=self._compile_solvers, name='compiler',
                                          daemon=True)
        self._compiler.start()
        self.get_logger().info(
            f'ready: {len(self.settings.joint_names)} joints, mode {self.settings.mode.value}, '
            f'servo period {self.settings.servo_period:g} s')

    def _declare_parameters(self):
        for name, default in DEFAULTS.items():
            descriptor = ParameterDescriptor(description=DESCRIPTIONS[name],
                                             read_only=name in READ_ONLY)
            low, high = RANGES.get(name, (None, None))
            if isinstance(low, int):
                descriptor.integer_range = [IntegerRange(from_value=low, to_value=high)]
            elif low is not None:
                descriptor.floating_point_range = [FloatingPointRange(from_value=low,
                                                                      to_value=high)]
            self.declare_parameter(name, default, descriptor)
        for key in PLATFORM_KEYS:
            # Only the platform.* a parameter file gives are declared, read-only: one
            # declared without a value makes rclpy answer nothing to a get_parameters
            # call that names it, which is what `ros2 param dump` sends. A typed probe
            # finds out whether the overrides have it.
            name = f'platform.{key}'
            kind = Parameter.Type.DOUBLE_ARRAY if key in ARRAY_KEYS else Parameter.Type.DOUBLE
            given = self.declare_parameter(name, kind).value is not None
            self.undeclare_parameter(name)
            if given:
                self.declare_parameter(name, kind, ParameterDescriptor(
                    description=PLATFORM_DESCRIPTIONS[key], read_only=True))

    def _parameter_values(self, changes=()):
        values = {name: parameter.value for name, parameter in self._parameters.items()}
        values.update({p.name: p.value for p in changes})
        return {name: list(value) if isinstance(value, (tuple, array.array)) else value
                for name, value in values.items() if value is not None}

    def _on_set_parameters(self, parameters):
        try:
            settings = PlannerSettings.from_parameters(self._parameter_values(parameters))
        except (ProblemError, ValueError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        self.settings = settings
        return SetParametersResult(successful=True)

    def _on_poses(self, message):
        self._on_pose_message(message, 'waypoints', poses_from_message)

    def _on_path(self, message):
        self._on_pose_message(message, 'path', path_from_message, 'poses[-1].header.stamp')

    def _on_pose_message(self, message, source, translate, time_field='time_from_start'):
        settings = self.settings
        try:
            if settings.platform is None:
                raise ProblemError(f'{source}: no platform geometry configured (platform.*)')
            if message.header.frame_id and message.header.frame_id != settings.frame_id:
                raise ProblemError(f'header.frame_id: {message.header.frame_id!r} is not the '
                                   f'configured frame {settings.frame_id!r}')
            if len(message.poses) > settings.max_waypoints:
                raise ProblemError(f'{source}: {len(message.poses)} poses exceed '
                                   f'max_waypoints {settings.max_waypoints}')
            positions, quaternions, *times = translate(message)
            times = times[0] if times else None
            strokes = check_request(settings, check_reachable(settings.platform, positions,
                                                              quaternions), None, times,
                                    time_field)
        except (ProblemError, KinematicsError) as error:
            self._report_rejected(str(error))
            return
        self._submit(_Request(strokes, None, source, cycle=settings.instruction_cycle,
                              times=times))

    def _on_servo_state(self, data):
        """Keep the servo's latest joint positions and velocities, in our joint order."""
        message = deserialize_message(data, JointState)
        names = list(message.name)
        expected = self.settings.joint_names
        missing = [n for n in expected if n not in names]
        if missing or len(message.position) != len(names):
            problem = (f'its joint names {names} lack {missing} (joint_names {list(expected)})'
                       if missing else f'it has {len(message.position)} positions for '
                                       f'{len(names)} names')
            if problem != self._servo_state_problem:
                self.get_logger().warning(f'servo state on {self._state_reader.state_topic} '
                                          f'ignored: {problem}')
            self._servo_state_problem = problem
            return
        order = [names.index(n) for n in expected]
        positions = np.asarray(message.position, dtype=float)[order]
        velocities = (np.asarray(message.velocity, dtype=float)[order]
                      if len(message.velocity) == len(names) else np.zeros(len(order)))
        if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(velocities))):
            return
        self._servo_state = MotionState(positions, velocities, np.zeros(len(order)))

    def _measured_start(self, settings):
        """
        Return the servo's measured state as a start, or None.

        Without the trajectory it executes (none published, or it has ended), this is all
        there is; a real drive reports some velocity noise at rest, so below REST_SHARE
        of the velocity limits the start counts as at rest.
        """
        state = self._servo_state
        if state is None or np.any(np.abs(state.velocities)
                                   > REST_SHARE * settings.limits.velocity):
            return state
        zeros = np.zeros_like(state.velocities)
        return MotionState(state.positions, zeros, zeros)

    def _on_stream_pose(self, message):
        """Add a pose to the stream and plan the horizon that ends at it."""
        settings = self.settings
        try:
            if settings.stream is None:
                raise ProblemError('pose_stream: set instruction_cycle > 0 to stream poses')
            if settings.platform is None:
                raise ProblemError('pose_stream: no platform geometry configured (platform.*)')
            if message.header.frame_id and message.header.frame_id != settings.frame_id:
                raise ProblemError(f'header.frame_id: {message.header.frame_id!r} is not the '
                                   f'configured frame {settings.frame_id!r}')
            positions, quaternions = pose_arrays([message.pose])
            stroke = check_reachable(settings.platform, positions, quaternions)[0]
            now = self.get_clock().now().nanoseconds
            stamp = message.header.stamp.sec * NANOSECONDS + message.header.stamp.nanosec
            offset = (stamp - now) / NANOSECONDS
            if stamp and abs(offset) > STREAM_STAMP_SLACK:
                raise ProblemError(
                    f'pose_stream: header.stamp {stamp / NANOSECONDS:.6f} s is '
                    f'{abs(offset):.3f} s {"ahead of" if offset > 0 else "behind"} the '
                    f"node's clock (more than {STREAM_STAMP_SLACK:g} s): stamp poses with the "
                    'ROS clock of this graph, or leave the stamp 0 to time them on arrival')
        except (ProblemError, KinematicsError) as error:
            self._report_rejected(str(error))
            return
        with self._condition:
            stream = self._stream
            if stream is None:
                self._stream = _Stream([stroke], [stamp or now], now)
                return
            if stamp == 0:
                cycle = int(round(settings.stream.cycle * NANOSECONDS))
                stamp = max(stream.arrivals_ns[-1] + cycle, now - cycle)
            if stamp <= stream.arrivals_ns[-1]:
                self._report_rejected(f'pose_stream: header.stamp {stamp / 1e9:.6f} s is not '
                                      f'after the previous pose')
                return
            stream.points.append(stroke)
            stream.arrivals_ns.append(stamp)
            stream.last_received_ns = now
            keep = settings.stream.window
            del stream.points[:-keep], stream.arrivals_ns[:-keep]
            window = _StreamWindow(np.array(stream.arrivals_ns))
            points = np.array(stream.points)
        self._submit(_Request(points, None, 'pose_stream', stream=window), acknowledge=False)

    def _check_stream_end(self):
        """End a stream silent for three cycles: stop at its last pose as soon as possible."""
        settings = self.settings
        with self._condition:
            stream = self._stream
            if stream is None or settings.stream is None or (
                    self.get_clock().now().nanoseconds - stream.last_received_ns
                    < 3 * settings.stream.cycle * NANOSECONDS):
                return
            self._stream = None
        # Also a stream of one pose: one that came after a gap of three cycles, which
        # ended the stream before it, is where the motion must end.
        self._submit(_Request(np.array(stream.points[-1:]), None, 'pose_stream stop'),
                     acknowledge=False)

    def _on_joints(self, message):
        settings = self.settings
        try:
            if message.header.frame_id and message.header.frame_id != settings.frame_id:
                raise ProblemError(f'header.frame_id: {message.header.frame_id!r} is not the '
                                   f'configured frame {settings.frame_id!r}')
            waypoints, duration, times = joint_waypoints_from_message(message,
                                                                      settings.joint_names)
            waypoints = check_request(settings, waypoints, duration, times)
        except ProblemError as error:
            self._report_rejected(str(error))
            return
        self._submit(_Request(waypoints, duration, 'joint_waypoints', times=times))

    async def _on_replan(self, request, response):
        """
        Plan the last valid request again; answer when the worker has planned it.

        Valid: planned, feasible or not, where a request refused with a reason is not.
        """
        with self._condition:
            last = self._last_request
        if last is None:
            response.success = False
            response.message = 'no waypoints received yet'
            return response
        future = Future(executor=self.executor)
        timeout = self.create_timer(REPLAN_TIMEOUT, lambda: future.done() or future.set_result(
            (False, f'planning did not finish in {REPLAN_TIMEOUT:g} s')))
        # Run on the executor when the worker sets the result, so that it wakes up and
        # resumes this coroutine.
        future.add_done_callback(lambda _: self.destroy_timer(timeout))
        # With the current parameters: a PoseArray's poses are an instruction cycle apart.
        cycle = self.settings.instruction_cycle if last.source == 'waypoints' else last.cycle
        self._submit(_Request(last.waypoints, last.duration, 'replan', future, cycle,
                              last.times))
        response.success, response.message = await future
        return response

    def _submit(self, request, acknowledge=True):
        if acknowledge:
            self._send_diagnostics(diagnostic_status(
                'jerk_planner: request', DiagnosticStatus.OK,
                f'accepted {request.waypoints.shape[0]} waypoints from {request.source}',
                {'waypoints': request.waypoints.shape[0], 'source': request.source}))
        with self._condition:
            superseded = self._pending
            self._pending = request
            self._condition.notify()
        if superseded is not None and superseded.future is not None:
            superseded.future.set_result((False, 'superseded by a newer request'))

    def _work(self):
        while True:
            with self._condition:
                while self._pending is None and not self._stopping:
                    self._condition.wait()
                if self._stopping:
                    return
                request, self._pending = self._pending, None
                self._solving_since = time.monotonic()
                self._protected, self._preempting = self._preempting, False
            try:
                outcome = self._plan_and_publish(request)
            except Exception as error:  # a failed plan must never kill the node
                self.get_logger().error(f'planning failed: {error!r}')
                outcome = (False, f'planning failed: {error}')
            if request.future is not None:
                request.future.set_result(outcome)

    def _preempted(self):
        """Whether the solve in progress should stop (:data:`PREEMPT_AFTER`)."""
        if self._stopping:
            return True
        if self._pending is None:
            return False
        running = time.monotonic() - self._solving_since
        return not self._protected or running >= PREEMPT_AFTER

    def _takeover(self, settings, lead):
        """Start time of the new plan (ns) and the state it starts from (None: unknown)."""
        now = self.get_clock().now().nanoseconds
        running = self._running
        if running is None:
            if self._state_reader is None:
                return now + int(lead * NANOSECONDS), None
            # A read can wait for the servo's state (up to STATE_READ_TIME, longer right
            # after start-up), so the lead counts from when it returns: counted from
            # before, a stream's first plans were 40 ms late at a 20 ms lead, every time.
            self._state_reader.read(lambda: self._servo_state is not None and bool(
                np.any(np.abs(self._servo_state.velocities) > SERVO_STATE_SNAP)))
            earliest = self.get_clock().now().nanoseconds + int(lead * NANOSECONDS)
            executing = self._state_reader.command_from(earliest)
            if executing is not None:
                stamp, *state = executing
                return stamp, MotionState(*state)
            return earliest, self._measured_start(settings)
        period = int(round(settings.servo_period * NANOSECONDS))
        steps = -(-(now + int(lead * NANOSECONDS) - running.stamp_ns) // period)
        stamp = running.stamp_ns + max(steps, 0) * period
        return stamp, MotionState.of_plan(running.plan, (stamp - running.stamp_ns) / NANOSECONDS)

    def _plan_in_time(self, settings, request):
        """
        Plan so that the result is published before its takeover instant.

        A plan that takes over from a running one in the past would make the servo join it
        part-way, breaking continuity; so unless ``transport_margin`` is still left when
        planning ends (its messages built), the request is planned again with a lead of
        ``replan_lead_time`` and twice the measured solve time (:func:`_in_time`; with
        half the lead time as the margin, plans with 11-37 ms left had been solved again,
        a 100-pose request 164, 397 and 355 ms). A first plan just starts later. The first
        attempt of a
        request takes that longer lead already where the longest of the last
        :data:`RECENT_SOLVES` requests of as many waypoints needed it: a 100-pose request
        solved in 0.5 s was otherwise solved twice, and published after 1-2 s. Over DDS,
        100 100-pose requests at the 20 ms cycle: p99 758 ms rather than 1405 with the last
        request's solve alone (whose time varies 3-10x from one request to the next).
        """
        recent = self._solve_times.setdefault(request.waypoints.shape[0],
                                              collections.deque(maxlen=RECENT_SOLVES))
        lead = _first_lead(settings, recent)
        for _ in range(MAX_PLANNING_ATTEMPTS):
            started = time.monotonic()
            stamp, start = self._takeover(settings, lead)
            if (start is None and self._running is None and self._state_reader is not None
                    and request.waypoints.shape[0] < 2):
                ignored = self._servo_state_problem
                raise ProblemError(
                    'waypoints: a single waypoint needs the current position, and no servo '
                    f"state arrived on {self.get_parameter('state_topic').value} " + (
                        f'that could be used ({ignored})' if ignored else
                        f'(none was discovered within {STATE_DISCOVERY_TIME:g} s of '
                        'start-up, or the one discovered publishes none yet)')
                    + '; send the start as well')
            if self._running is None and start is not None and np.allclose(
                    request.waypoints[0], start.positions, rtol=0, atol=SERVO_STATE_SNAP) and (
                    not np.any(start.velocities) and not np.any(start.accelerations)):
                start = None
            result = plan_request(settings, request.waypoints, request.duration, start,
                                  SolverOptions(preempted=self._preempted),
                                  cycle=request.cycle, times=request.times)
            recent.append(time.monotonic() - started)
            if not result.feasible:
                return result, stamp, None
            messages = self._messages(result, stamp, settings)
            now = self.get_clock().now().nanoseconds
            if _in_time(settings, stamp, now):
                return result, stamp, messages
            if start is None:
                stamp = now + int(settings.replan_lead_time * NANOSECONDS)
                return result, stamp, self._messages(result, stamp, settings)
            solve_time = time.monotonic() - started
            lead = _lead_after(settings, solve_time)
            self.get_logger().info(
                f'planning again ({request.source}, {request.waypoints.shape[0]} waypoints) '
                f'with a lead of {lead * 1e3:.0f} ms: the solve took {solve_time * 1e3:.1f} ms '
                f'and left {(stamp - now) / 1e6:.1f} ms before the takeover')
        raise ProblemError(f'planning took longer than its lead time in '
                           f'{MAX_PLANNING_ATTEMPTS} attempts (last lead {lead:.3f} s)')

    def _plan_stream(self, settings, request):
        """
        Plan one horizon of a stream (:mod:`jerk_planner.core.streaming`).

        A plan not ready 5 ms before its takeover instant is dropped, and the running one
        continues, so the command never jumps.
        """
        window = request.stream
        stamp, start = self._takeover(settings, settings.stream.lead)
        if start is None:
            zeros = np.zeros(request.waypoints.shape[1])
            start = MotionState(request.waypoints[0], zeros, zeros)
        problem = horizon_problem(request.waypoints,
                                  (window.arrivals_ns - stamp) / NANOSECONDS, 0.0, start,
                                  settings.stream, settings.limits, settings.servo_period,
                                  settings.min_interval, joint_names=settings.joint_names)
        if problem is None:
            newest = (window.arrivals_ns[-1] - stamp) / NANOSECONDS + settings.stream.delay
            raise ProblemError(f'pose_stream: no pose is due after the takeover (the newest '
                               f'is due {newest * 1e3:.1f} ms after it): its header.stamp is '
                               f'more than stream.horizon cycles before the takeover')
        budget = (stamp - self.get_clock().now().nanoseconds) / NANOSECONDS - PUBLISH_MARGIN
        options = STREAM_OPTIONS.within(budget)
        result = check_strokes(with_stop(plan_horizon(problem, options), options), settings)
        if not result.feasible:
            return result, stamp, None
        running = self._running
        if running is not None and keeps_catching_up(
                running.plan, running.stamp_ns / NANOSECONDS, result, stamp / NANOSECONDS):
            return result, stamp, KEEP_RUNNING
        messages = self._messages(result, stamp, settings)
        late = self.get_clock().now().nanoseconds - stamp + TRANSPORT_MARGIN * NANOSECONDS
        if late > 0:
            raise ProblemError(f'pose_stream: the plan was ready {late / 1e6:.1f} ms too late '
                               f'for its takeover (solved in {result.solve_time_s * 1e3:.1f} '
                               f'ms: {result.message}); dropped (raise stream.lead_time)')
        return result, stamp, messages

    def _plan_and_publish(self, request):
        settings = self.settings
        try:
            if request.stream is not None:
                result, stamp, messages = self._plan_stream(settings, request)
            elif request.source == 'pose_stream stop':
                result, stamp, messages = self._plan_in_time(
                    replace(settings, mode=Mode.MIN_TIME, timing='free', part_size=0),
                    request)
            else:
                result, stamp, messages = self._plan_in_time(settings, request)
        except Preempted:
            self._preempting = True
            self.get_logger().info(f'superseded while planning ({request.source}, '
                                   f'{request.waypoints.shape[0]} waypoints): planning the '
                                   'newer request')
            return False, 'superseded by a newer request'
        except NothingToPlan as error:
            if request.source != 'pose_stream stop':
                self._report_rejected(str(error))
                return False, str(error)
            message = 'pose_stream: ended; the command is already at its last pose'
            self._send_diagnostics(diagnostic_status('jerk_planner: plan', DiagnosticStatus.OK,
                                                     message, {'status': 'ok'}))
            return True, message
        except ProblemError as error:
            self._report_rejected(str(error))
            return False, str(error)
        if request.source in ('waypoints', 'path', 'joint_waypoints'):
            with self._condition:
                self._last_request = request
        if messages is KEEP_RUNNING:
            arrival = self._running.stamp_ns / NANOSECONDS + newest_time(self._running.plan)
            message = (f'pose_stream: catching up, the running plan reaches the stream '
                       f'{(arrival - stamp / NANOSECONDS) * 1e3:.0f} ms after this takeover')
            self._send_diagnostics(diagnostic_status('jerk_planner: plan', DiagnosticStatus.OK,
                                                     message, {'status': 'catching_up'}))
            return True, message
        if not result.feasible:
            self._publish_diagnostics(result)
            self.get_logger().warning(f'not published: {result.message}')
            return False, result.message
        # The servo's trajectory first: its diagnostics cost 0.4 ms (4-pose requests over
        # DDS), which had delayed every plan.
        self.trajectory_publisher.publish(messages[0])
        self.knot_publisher.publish(messages[1])
        self._publish_diagnostics(result)
        self._running = _Running(result, stamp)
        if self._state_reader is not None:
            self._state_reader.close()
            self._state_reader = None
        ratios = result.peak_ratios
        summary = (f'T={result.execution_time:.6g} s, objective {result.objective:.6g}, '
                   f'peak ratios v {ratios[0]:.3f} a {ratios[1]:.3f} j {ratios[2]:.3f}')
        self.get_logger().info(
            f'published ({request.source}) {(time.monotonic() - request.received) * 1e3:.1f} ms '
            f'after the request arrived (solved in {result.solve_time_s * 1e3:.1f} ms): {summary}')
        return True, summary

    def _messages(self, result, stamp, settings):
        """Serialize the servo-period and the knot JointTrajectory of a plan at ``stamp``."""
        samples = result.samples
        period_ns = int(round(settings.servo_period * NANOSECONDS))
        offsets = np.arange(samples.times.size, dtype=np.int64) * period_ns
        offsets[-1] = int(round(samples.times[-1] * NANOSECONDS))
        dense = encode_joint_trajectory(settings.joint_names, settings.frame_id, stamp, offsets,
                                        samples.positions, samples.velocities,
                                        samples.accelerations)
        spline = result.spline
        knots = encode_joint_trajectory(settings.joint_names, settings.frame_id, stamp,
                                        np.round(spline.times * NANOSECONDS).astype(np.int64),
                                        spline.positions, spline.velocities,
                                        spline.accelerations)
        return dense, knots

    def _publish_diagnostics(self, result):
        ratios = result.peak_ratios
        values = {'status': result.status.value, 'mode': result.problem.mode.value,
                  'execution_time': result.execution_time, 'objective': result.objective,
                  'solve_time_s': result.solve_time_s, 'iterations': result.iterations,
                  'solver': result.solver, 'converged': result.converged,
                  'peak_ratio.velocity': ratios[0], 'peak_ratio.acceleration': ratios[1],
                  'peak_ratio.jerk': ratios[2]}
        if result.min_feasible_time is not None:
            values['min_feasible_time'] = result.min_feasible_time
        if result.max_retiming is not None:
            values['max_retiming'] = result.max_retiming
        for kind, limit in zip(('velocity', 'acceleration', 'jerk'),
                               result.problem.limits.as_rows()):
            values[f'limits.{kind}'] = ','.join(f'{v:.9g}' for v in limit)
        level = DiagnosticStatus.OK if result.feasible else DiagnosticStatus.ERROR
        self._send_diagnostics(diagnostic_status('jerk_planner: plan', level, result.message,
                                                 values))

    def _report_rejected(self, reason):
        self.get_logger().error(f'request rejected: {reason}')
        self._send_diagnostics(diagnostic_status('jerk_planner: plan', DiagnosticStatus.ERROR,
                                                 f'request rejected: {reason}',
                                                 {'status': 'rejected'}))

    def _send_diagnostics(self, status):
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics_publisher.publish(array)
        self.status_publisher.publish(status)

    def _compile_solvers(self):
        """
        Compile the dense SQP of the prepared sizes where the solver cache lacks it.

        Once per machine (and casadi and package version): plans are the same before, only
        slower, and each size's solves use its library as soon as it is written.
        """
        started = time.monotonic()
        statuses = compile_solvers(
            len(self.settings.joint_names), PREPARED_INTERVALS,
            should_stop=lambda: self._stopping,
            starting=lambda count: self.get_logger().info(
                f'compiling the dense SQP for {count} intervals (once, in the background)'))
        compiled = [count for count, status in statuses.items() if status == 'compiled']
        failed = [count for count, status in statuses.items() if status == 'failed']
        if self._stopping:
            return
        if compiled:
            self.get_logger().info(
                f'dense SQP compiled for {count_range(compiled)} intervals in '
                f'{time.monotonic() - started:.1f} s, into the solver cache')
        if failed:
            self.get_logger().warning(
                f'dense SQP not compiled for {count_range(failed)} intervals (the reason is on '
                'stderr): its solves stay interpreted, the same plans about 1.7x slower')

    def stop(self):
        with self._condition:
            self._stopping = True
            self._condition.notify()
        self._worker.join(timeout=5.0)
        self._compiler.join(timeout=5.0)
        if self._state_reader is not None and not self._worker.is_alive():
            self._state_reader.close()


def main(args=None):
    thread_policy.apply()
    sys.setswitchinterval(GIL_SWITCH_INTERVAL)
    rclpy.init(args=args)
    node = None
    try:
        node = PlannerNode()
        # One executor thread: planning has its own thread, and the replan service awaits
        # it. rclpy's MultiThreadedExecutor delivered a PoseArray to its callback 30-130 ms
        # late in one request of five (p50 4 ms); this one within 2 ms (issue #6).
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ProblemError, InvalidParameterValueException) as error:
        print(f'planner: invalid parameters: {error}', file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.stop()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

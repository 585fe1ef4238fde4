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
The ``mock_servo`` node: tracks the planner's trajectory at the servo period and logs it.

Subscribes ``/jerk_planner/joint_trajectory`` (remappable; RELIABLE + TRANSIENT_LOCAL, so
it gets the last plan on start), steps the actuator model of
:mod:`jerk_planner.core.servo_model` once per servo period, stepping as many periods as have
elapsed in each timer tick, so the simulated rate is exact whatever the timer's jitter, and
samples are stamped on the trajectory's own time base. Publishes ``~/joint_states`` and
its status on ``/diagnostics``, and the newest trajectory it received, as received, on
``~/active_trajectory`` (latched), so that a planner restarted mid-motion can take over
from the command it is executing. Logs to a rosbag2 MCAP bag (see :mod:`jerk_planner.bags.bag`):
the received trajectories, waypoints and planner diagnostics as raw CDR, and per servo
step the commanded state, the actual state and the tracking error as
``sensor_msgs/JointState`` on ``/mock_servo/commanded``, ``/mock_servo/actual`` and
``/mock_servo/tracking_error`` (effort: feed-forward force, applied force and their
difference, N). A trajectory takes over at its header stamp: until then the running one
goes on (or the servo holds its last command); one whose start is already past is executed
from the offset it has reached.
"""

from dataclasses import fields, replace
from datetime import datetime, timezone
from pathlib import Path
import signal
import sys
import threading

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
import rclpy
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from .messages import diagnostic_status, NANOSECONDS, sampled_trajectory_from_cdr
from .planner_node import LATCHED, TRAJECTORY_QOS
from .. import thread_policy
from ..bags.bag import BagError
from ..bags.servo_log import open_servo_bag, RAW_TOPICS, TRAJECTORY_TOPIC, write_step
from ..core.execution import TrajectoryExecutor
from ..core.problem import ProblemError
from ..core.servo_model import ActuatorParameters, ServoModel


def confined_bag_directory(root, name) -> Path:
    """``root/name``, refusing names that would leave ``root`` (no ``..``, no absolute)."""
    root = Path(root).resolve()
    target = (root / name).resolve()
    if name in ('', '.') or root not in target.parents:
        raise ValueError(f'bag_name: {name!r} must name a folder inside output_dir {root}')
    return target


#: The servo's own parameters, all read-only: name, default, description, range (the
#: ``actuator.*`` ones come from :class:`ActuatorParameters`).
SERVO_PARAMETERS = (
    ('servo_period', 0.001, 'servo period, s', (1e-4, 0.1)),
    ('output_dir', 'runs', 'folder for bags', None),
    ('bag_name', '', "bag folder name inside output_dir ('': the UTC time at start-up, so a "
                     'restart from a parameter dump writes a new bag)', None),
    ('max_command_jump', 0.001, 'largest jump of the command a new trajectory may cause at '
                                'its takeover, m; beyond it the trajectory is refused',
     (0.0, 1.0)),
    ('settle_time', 0.5, 'how long to keep logging after a trajectory ends, s', (0.0, 60.0)),
    ('flush_period', 0.25, 'the bag is flushed at least this often, s (the most a kill '
                           'loses)', (0.01, 60.0)),
)


def _descriptor(name, description, bounds, read_only):
    """One parameter's own descriptor (rclpy names it; a shared one named them all alike)."""
    descriptor = ParameterDescriptor(name=name, description=description, read_only=read_only)
    if bounds is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(bounds[0]),
                                                              to_value=float(bounds[1]))]
    return descriptor


class MockServoNode(Node):

    def __init__(self):
        super().__init__('mock_servo')
        values = {name: self.declare_parameter(name, default, _descriptor(
            name, description, bounds, read_only=True)).value
            for name, default, description, bounds in SERVO_PARAMETERS}
        self.period = values['servo_period']
        self.max_command_jump = values['max_command_jump']
        self.settle_time = values['settle_time']
        self.actuator = ActuatorParameters(**{
            item.name: float(self.declare_parameter(
                f'actuator.{item.name}', item.default, _descriptor(
                    f'actuator.{item.name}', item.metadata['description'],
                    item.metadata['range'], not item.metadata['adjustable'])).value)
            for item in fields(ActuatorParameters)})
        self.add_on_set_parameters_callback(self._on_set_parameters)
        bag_name = values['bag_name'] or datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')
        directory = confined_bag_directory(values['output_dir'], bag_name)
        self.period_ns = int(round(self.period * NANOSECONDS))
        self.bag = open_servo_bag(directory, values['flush_period'])
        self.model = None
        self.execution = TrajectoryExecutor(int(self.settle_time * NANOSECONDS),
                                            self.max_command_jump)
        self.next_step_ns = None
        self.trajectories_received = 0
        self.samples_logged = 0
        self.create_subscription(JointTrajectory, TRAJECTORY_TOPIC, self._on_trajectory,
                                 TRAJECTORY_QOS, raw=True)
        for topic, typename in RAW_TOPICS:
            message_type = {'geometry_msgs/msg/PoseArray': PoseArray,
                            'trajectory_msgs/msg/JointTrajectory': JointTrajectory,
                            'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray}[typename]
            self.create_subscription(message_type, topic, self._logger_for(topic), 10,
                                     raw=True)
        self.state_publisher = self.create_publisher(JointState, '~/joint_states', 10)
        self.active_publisher = self.create_publisher(JointTrajectory, '~/active_trajectory',
                                                      LATCHED)
        self.diagnostics_publisher = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(self.period, self._tick)
        self.create_timer(0.5, self._publish_status)
        self.get_logger().info(f'logging to {self.bag.directory} (resonance '
                               f'{self.actuator.resonance_hz:.1f} Hz)')

    def _on_set_parameters(self, parameters):
        """Change the controller's gains and saturations while running; refuse the rest."""
        changes = {p.name.split('.', 1)[1]: p.value for p in parameters
                   if p.name.startswith('actuator.')}
        try:
            actuator = replace(self.actuator, **changes)
        except ProblemError as error:
            return SetParametersResult(successful=False, reason=str(error))
        self.actuator = actuator
        if self.model is not None:
            self.model.parameters = actuator
        return SetParametersResult(successful=True)

    def _logger_for(self, topic):
        def log(data):
            self.bag.write_raw(topic, data, self.get_clock().now().nanoseconds)
        return log

    def _on_trajectory(self, data):
        now = self.get_clock().now().nanoseconds
        self.bag.write_raw(TRAJECTORY_TOPIC, data, now)
        trajectory = sampled_trajectory_from_cdr(data, self.period_ns)
        if trajectory is None:
            self.get_logger().warning('ignored a trajectory without points, velocities or '
                                      'accelerations')
            return
        ended = now - trajectory.end_ns
        if ended > 0:
            # A planner's latched plan, met by a servo started after it had ended.
            self.get_logger().info(f'ignored a trajectory that ended {ended / 1e9:.3f} s '
                                   'before it arrived: nothing to execute')
            return
        self.trajectories_received += 1
        if self.model is None:
            self.model = ServoModel(self.actuator, self.period, trajectory.positions[0])
            self.next_step_ns = trajectory.stamp_ns - (
                -(-(trajectory.stamp_ns - now) // self.period_ns)) * self.period_ns
        if trajectory.stamp_ns < now:
            late = (now - trajectory.stamp_ns) / 1e6
            self.get_logger().warning(f'trajectory start is {late:.1f} ms in the past: '
                                      'executing from that offset')
        self.execution.offer(trajectory)
        self.active_publisher.publish(data)

    def _tick(self):
        if self.model is None:
            return
        now = self.get_clock().now().nanoseconds
        refusals = len(self.execution.refusals)
        while self.next_step_ns <= now:
            command, logging = self.execution.command_at(self.next_step_ns)
            step = self.model.step(*command)
            if logging:
                feedforward = self.model.feedforward_force(command[1], command[2])
                write_step(self.bag, self.next_step_ns, self.execution.current.names, command,
                           feedforward, step)
                self.samples_logged += 1
            self.next_step_ns += self.period_ns
        for jump in self.execution.refusals[refusals:]:
            self.get_logger().error(
                f'refused a trajectory: its command at takeover is {jump * 1e3:.3f} mm from '
                f'the current one (max_command_jump {self.max_command_jump * 1e3:g} mm); '
                'holding the current command')
        state = JointState(name=list(self.execution.current.names),
                           position=self.model.positions.tolist(),
                           velocity=self.model.velocities.tolist())
        state.header.stamp = self.get_clock().now().to_msg()
        self.state_publisher.publish(state)

    def executing(self) -> bool:
        return self.next_step_ns is not None and self.execution.executing(self.next_step_ns)

    def _publish_status(self):
        status = diagnostic_status(
            'mock_servo: execution', DiagnosticStatus.OK,
            'executing' if self.executing() else 'idle',
            {'trajectories_received': self.trajectories_received,
             'trajectories_refused': len(self.execution.refusals),
             'samples_logged': self.samples_logged, 'bag': str(self.bag.directory)})
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics_publisher.publish(array)

    def close(self):
        self.bag.close()


def main(args=None):
    # The events executor (rclpy's C++ one) takes about half the CPU of the single-threaded
    # executor at the 1 kHz tick (measured 3-4 s against 7-9 s of CPU per 10 s streaming),
    # which leaves the machine's cores to the planner.
    # rclpy's own SIGINT handler raises KeyboardInterrupt wherever the main thread is, which
    # could cut a servo step's three bag records apart; the handlers here only ask the spin
    # loop to stop between callbacks, and the bag is finalised after it.
    thread_policy.apply()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda *_: stop.set())
    node = None
    try:
        try:
            node = MockServoNode()
        except (ProblemError, BagError, ValueError, InvalidParameterValueException) as error:
            print(f'mock_servo: invalid parameters: {error}', file=sys.stderr)
            return 2
        executor = EventsExecutor()
        executor.add_node(node)
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    except ExternalShutdownException:
        pass
    finally:
        if node is not None:
            node.close()
            node.get_logger().info(f'bag finalised: {node.bag.directory}')
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

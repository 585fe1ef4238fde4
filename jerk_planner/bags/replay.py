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
``jerk-planner replay``: plan a bag's recorded waypoints again with other parameters.

The requests recorded in a servo bag (``/jerk_planner/waypoints`` and
``/jerk_planner/joint_waypoints``) are planned in order, each starting where the previous
plan ends (as the planner node does when a request arrives after the last plan finished),
and the concatenated command goes through the actuator model in process, faster than real
time, into a new bag, so that ``jerk-planner analyze A --compare B`` compares two parameter
sets on the same input.
"""

from pathlib import Path

import numpy as np

from .bag import BagError, read_messages
from .servo_log import open_servo_bag, write_limits, write_step, write_trajectory
from ..codec.waypoint_messages import (joint_waypoints_from_message, path_from_message,
                                       poses_from_message)
from ..core.planner_settings import PlannerSettings
from ..core.poses import ros_parameters
from ..core.problem_file import read_yaml
from ..core.request import MotionState, plan_request
from ..core.servo_model import ActuatorParameters, ServoModel
from ..core.stewart import check_reachable

REQUEST_TOPICS = ('/jerk_planner/waypoints', '/jerk_planner/joint_waypoints',
                  '/jerk_planner/path')
START_NS = 1_700_000_000 * 1_000_000_000


def recorded_requests(bag, settings):
    """Return the bag's requests in log order: (waypoints, duration, cycle, times)."""
    contents = read_messages(bag, REQUEST_TOPICS)
    entries = sorted((time, topic, message) for topic in REQUEST_TOPICS
                     for time, message in contents.topics.get(topic, []))
    if not entries:
        raise BagError(f'{contents.path}: no recorded requests on {", ".join(REQUEST_TOPICS)}')
    requests = []
    for _, topic, message in entries:
        if topic != REQUEST_TOPICS[1] and settings.platform is None:
            raise BagError('replay: the bag has poses but the parameters have no platform')
        if topic == REQUEST_TOPICS[0]:
            positions, quaternions = poses_from_message(message)
            requests.append((check_reachable(settings.platform, positions, quaternions), None,
                             settings.instruction_cycle, None))
        elif topic == REQUEST_TOPICS[1]:
            waypoints, duration, times = joint_waypoints_from_message(message,
                                                                      settings.joint_names)
            requests.append((waypoints, duration, 0.0, times))
        else:
            positions, quaternions, times = path_from_message(message)
            requests.append((check_reachable(settings.platform, positions, quaternions), None,
                             0.0, times))
    return requests


def replan(bag, params):
    """Plan the bag's requests with the settings of ``params``; the list of plans."""
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(params)))
    plans = []
    for waypoints, duration, cycle, times in recorded_requests(bag, settings):
        start = None if not plans else MotionState.of_plan(plans[-1], float('inf'))
        result = plan_request(settings, waypoints, duration, start, cycle=cycle, times=times)
        if not result.feasible:
            raise BagError(f'replay: request {len(plans)} is not feasible with {params}: '
                           f'{result.message}')
        plans.append(result)
    return settings, plans


def replay(bag, params, out_dir) -> Path:
    """Replan, run the actuator model over the plans back to back, write a servo bag."""
    settings, plans = replan(bag, params)
    out = Path(out_dir)
    writer = open_servo_bag(out)
    write_limits(writer, START_NS, settings.limits, f'replay of {bag} with {params}')
    first = plans[0].samples
    model = ServoModel(ActuatorParameters(), settings.servo_period, first.positions[0])
    period_ns = int(round(settings.servo_period * 1e9))
    time_ns = START_NS
    for result in plans:
        samples = result.samples
        write_trajectory(writer, time_ns, settings.joint_names, settings.frame_id, samples)
        for k in range(samples.times.size - 1):
            command = (samples.positions[k], samples.velocities[k], samples.accelerations[k])
            step = model.step(*command)
            write_step(writer, time_ns, settings.joint_names, command,
                       model.feedforward_force(command[1], command[2]), step)
            time_ns += period_ns
    last = samples.positions[-1]
    step = model.step(last, np.zeros_like(last), np.zeros_like(last))
    write_step(writer, time_ns, settings.joint_names, (last, np.zeros_like(last), 0),
               np.zeros_like(last), step)
    writer.close()
    return out

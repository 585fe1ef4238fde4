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

import os
import random

from jerk_planner import thread_policy
from jerk_planner.config_files import config_path
from jerk_planner.core.problem_file import load_problem
import pytest

# The package's thread policy, as in every entry point (the nodes the tests start apply it too).
thread_policy.apply()
# Every test run gets its own DDS domain on localhost, before any rclpy participant exists.
os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 100))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_LOG_DIR', os.path.join(os.getcwd(), 'runs', 'ros_log'))
# The dense SQP's compiled libraries (jerk_planner.core.solvers.compiled) in the checkout's
# runs/, kept from one test run to the next, rather than in the user's cache.
os.environ.setdefault('JERK_PLANNER_CACHE', os.path.join(os.getcwd(), 'runs', 'solver_cache'))
# The same Fast DDS profile as the nodes the tests start (see jerk_planner.processes).
os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(config_path('fastdds_localhost.xml')))


@pytest.fixture(scope='session', autouse=True)
def compiled_node_solvers():
    """
    Compile the planner node's dense SQP sizes before any test (once per checkout).

    Otherwise, on a machine's first run, the nodes the tests start compile them in the
    background, and tests that time the node's solves against its lead share the cores
    with the compiler (one such test failed that way). The first start itself is tested on
    an empty cache of its own (test_ros_conventions).
    """
    from jerk_planner.core.planner import compile_solvers
    from jerk_planner.ros.planner_node import PREPARED_INTERVALS
    compile_solvers(6, PREPARED_INTERVALS)


@pytest.fixture(scope='session')
def case_a():
    return load_problem(config_path('gasparetto_6dof.yaml'))


@pytest.fixture(scope='session')
def case_b():
    return load_problem(config_path('stewart_paper.yaml'))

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
Running the nodes as processes on an isolated DDS domain (the demo and the tests).

Each session gets its own ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``,
so parallel runs never see each other and nothing leaves the machine, and Fast DDS gets a
shared-memory segment that holds a whole plan (``config/fastdds_localhost.xml``).
"""

import contextlib
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import time

from .config_files import config_path


def isolated_environment(log_dir, domain_id=None) -> dict:
    """Return the current environment on a fresh DDS domain, limited to localhost."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id if domain_id is not None else random.randint(1, 100))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_LOG_DIR'] = str(log_dir)
    prefixes = [sys.prefix] + [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                               if p and p != sys.prefix]
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(prefixes)
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(config_path('fastdds_localhost.xml')))
    return env


@contextlib.contextmanager
def this_process_in(env):
    """Put this process (its own client node) in ``env`` meanwhile; restore it after."""
    previous = {key: os.environ.get(key) for key in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for key, value in previous.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def start_node(module: str, arguments, env, log_path) -> subprocess.Popen:
    """Start ``python -m jerk_planner.<module> --ros-args ...`` (``ros.planner_node``), logged."""
    Path(log_path).parent.mkdir(parents=True, exist_ok=True)
    log = open(log_path, 'w')
    return subprocess.Popen([sys.executable, '-m', f'jerk_planner.{module}', '--ros-args',
                             *arguments], env=env, stdout=log, stderr=subprocess.STDOUT)


def stop_node(process: subprocess.Popen, timeout=15.0) -> int:
    """SIGINT, then wait; SIGKILL only if it does not exit in time. Returns the exit code."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    return process.returncode


def wait_until(predicate, timeout, spin=None, step=0.02) -> bool:
    """Poll ``predicate`` (spinning ``spin`` between polls) until true or ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if spin is not None:
            spin(step)
        else:
            time.sleep(step)
    return predicate()

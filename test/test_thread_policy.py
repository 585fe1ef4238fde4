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

"""The thread policy: one BLAS thread, so results do not depend on the machine's cores."""

import os
import subprocess
import sys

from jerk_planner import thread_policy

#: The first horizons of the paper's streamed roll, in a process of its own: the minimum-time
#: fallbacks there end in other local optima when BLAS rounds differently.
STREAM_DIGEST = """
import hashlib
from jerk_planner import thread_policy
thread_policy.apply()
from jerk_planner.config_files import config_path
from jerk_planner.core.planner_settings import PlannerSettings
from jerk_planner.core.poses import load_platform, roll_trajectory, ros_parameters
from jerk_planner.core.problem_file import read_yaml
from jerk_planner.core.stewart import check_reachable
from jerk_planner.core.streaming import run_stream
from jerk_planner.experiment import STREAMS
params = config_path('stewart_platform.yaml')
settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(params)))
geometry = load_platform(params)
_, positions, quaternions = roll_trajectory(geometry)
strokes = check_reachable(geometry, positions, quaternions)[:8]
run = run_stream(strokes, STREAMS['streaming_3'], settings.limits, settings.servo_period,
                 settings.min_interval)
assert set(thread_policy.thread_counts().values()) == {1}, thread_policy.thread_counts()
print(hashlib.sha256(run.samples.positions.tobytes()).hexdigest())
"""


def test_every_blas_library_runs_one_thread():
    counts = thread_policy.thread_counts()
    assert counts and set(counts.values()) == {1}, counts
    for name in thread_policy.THREAD_VARIABLES:
        assert os.environ[name] == '1'


def test_stream_is_the_same_whatever_blas_threads_the_environment_asks_for():
    digests = set()
    for threads in ('1', '2'):
        env = {**os.environ, 'OPENBLAS_NUM_THREADS': threads, 'OMP_NUM_THREADS': threads}
        done = subprocess.run([sys.executable, '-c', STREAM_DIGEST], env=env,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        digests.add(done.stdout.strip())
    assert len(digests) == 1

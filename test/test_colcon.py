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

"""``colcon build`` (colcon and ament_package from PyPI) installs executables that start."""

import os
from pathlib import Path
import shutil
import subprocess
import sys

from jerk_planner.processes import isolated_environment, stop_node, wait_until
import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    workspace = tmp_path_factory.mktemp('colcon_ws')
    files = subprocess.run(['git', 'ls-files'], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    for name in files:
        target = workspace / 'src' / 'jerk_planner' / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, target)
    env = dict(os.environ, PATH=f'{Path(sys.executable).parent}{os.pathsep}{os.environ["PATH"]}')
    done = subprocess.run([str(Path(sys.executable).with_name('colcon')), 'build',
                           '--packages-select', 'jerk_planner'], cwd=workspace, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return workspace


@pytest.mark.parametrize('executable', ['planner', 'mock_servo'])
def test_installed_executables_start(workspace, executable, tmp_path):
    install = workspace / 'install' / 'jerk_planner'
    program = install / 'lib' / 'jerk_planner' / executable
    assert program.is_file()
    env = isolated_environment(tmp_path / 'ros_log', int(os.environ['ROS_DOMAIN_ID']))
    site = next(install.glob('lib/python3*/site-packages'))
    env['PYTHONPATH'] = str(site)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([str(install), env['AMENT_PREFIX_PATH']])
    params = install / 'share' / 'jerk_planner' / 'config' / 'stewart_platform.yaml'
    arguments = (['--params-file', str(params)] if executable == 'planner'
                 else ['-p', f'output_dir:={tmp_path}'])
    log = tmp_path / 'out.log'
    with open(log, 'w') as output:
        process = subprocess.Popen([sys.executable, str(program), '--ros-args', *arguments],
                                   env=env, stdout=output, stderr=subprocess.STDOUT)
    ready = 'ready:' if executable == 'planner' else 'logging to'
    started = wait_until(lambda: ready in log.read_text() or process.poll() is not None, 30.0)
    text = log.read_text()
    assert started and ready in text, text
    assert stop_node(process) == 0, log.read_text()

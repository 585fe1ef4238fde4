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
ament_flake8 over the package, as in the ament_python template, in a process of its own.

flake8 forks its workers: forked from this test process after a test's rclpy context had
started DDS threads, a worker crashed (segmentation fault in flake8-quotes) and the pool
waited for it forever, so the linter must not share the process with the node tests.
"""
from pathlib import Path
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parent.parent
CHECK = ('import sys\n'
         'from ament_flake8.main import main_with_errors\n'
         'rc, errors = main_with_errors(argv=sys.argv[1:])\n'
         'print("\\n".join(errors))\n'
         'sys.exit(rc)\n')


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    done = subprocess.run([sys.executable, '-c', CHECK, str(ROOT / 'jerk_planner'),
                           str(ROOT / 'test'), str(ROOT / 'setup.py')],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, f'code style errors / warnings:\n{done.stdout}{done.stderr}'

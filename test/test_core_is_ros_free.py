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

"""The numeric core imports no ROS: it runs on numpy and scipy alone."""
from pathlib import Path
import subprocess
import sys

CORE = Path(__file__).resolve().parent.parent / 'jerk_planner' / 'core'


def test_core_modules_import_no_ros():
    modules = sorted('.'.join(('jerk_planner', 'core', *p.relative_to(CORE).with_suffix('').parts))
                     for p in CORE.rglob('*.py') if p.stem != '__init__')
    assert 'jerk_planner.core.solvers.dense_sqp' in modules
    code = (f'import sys\nfor m in {modules!r}: __import__(m)\n'
            'roots = {m.split(".")[0] for m in sys.modules}\n'
            'bad = sorted(r for r in roots if r in ("rclpy", "rosidl_runtime_py")'
            ' or r.endswith(("_msgs", "_srvs")))\n'
            'assert not bad, bad\n'
            'assert "matplotlib" not in roots, "the core imports matplotlib"')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr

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

"""Every Python file carries the Apache-2.0 header (ament_copyright where it is installed)."""
from pathlib import Path
import re

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: The opening comment of every file: the Apache-2.0 notice, any year.
HEADER = re.compile(r"""# Copyright 20\d\d jerk_planner developers
#
# Licensed under the Apache License, Version 2.0 \(the "License"\);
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
""")


@pytest.mark.copyright
@pytest.mark.linter
def test_copyright():
    try:
        from ament_copyright.main import main
    except ImportError:
        files = [ROOT / 'setup.py', *ROOT.glob('jerk_planner/**/*.py'), *ROOT.glob('test/*.py')]
        # The notice as the file's opening comment, not a phrase near the top (which this
        # file's own pattern would match).
        missing = [str(f.relative_to(ROOT)) for f in files if not HEADER.match(f.read_text())]
        assert not missing, f'files without the license header: {missing}'
    else:
        assert main(argv=[str(ROOT / 'jerk_planner'), str(ROOT / 'test')]) == 0

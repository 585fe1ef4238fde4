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

"""Where the package's shipped files are: the source tree or an installed share folder."""
from __future__ import annotations

from pathlib import Path
import sys

PACKAGE = 'jerk_planner'


def _share_directories():
    yield Path(__file__).resolve().parent.parent
    yield Path(sys.prefix) / 'share' / PACKAGE
    try:
        from ament_index_python.packages import get_package_share_directory
        yield Path(get_package_share_directory(PACKAGE))
    except (ImportError, LookupError, OSError):
        return


def config_path(name: str) -> Path:
    """Path of ``config/<name>``: the checkout's own, else ``share/jerk_planner/config``."""
    searched = []
    for directory in _share_directories():
        candidate = directory / 'config' / name
        if candidate.is_file():
            return candidate
        searched.append(str(candidate))
    raise FileNotFoundError(f'config/{name}: not found in {", ".join(searched)}')

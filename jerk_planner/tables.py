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

"""Tables: plain text for the terminal, Markdown for the docs pages."""
from __future__ import annotations


def _cell(value) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def table(headers, rows) -> str:
    """Align ``rows`` (sequences of cells) under ``headers`` in columns."""
    cells = [[_cell(c) for c in headers]] + [[_cell(c) for c in row] for row in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(headers))]
    lines = ['  '.join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in cells]
    lines.insert(1, '  '.join('-' * w for w in widths))
    return '\n'.join(lines)


def markdown_table(headers, rows) -> str:
    """Return ``rows`` under ``headers`` as a Markdown (GitHub) table."""
    def line(cells):
        return '| ' + ' | '.join(_cell(c).replace('|', '\\|') for c in cells) + ' |'
    return '\n'.join([line(headers), '|' + '---|' * len(headers)] + [line(r) for r in rows])


def count_range(counts) -> str:
    """Return counts as text: ``3-8`` for consecutive ones, else ``3, 5``; ``none`` if empty."""
    counts = list(counts)
    if len(counts) > 1 and counts == list(range(counts[0], counts[-1] + 1)):
        return f'{counts[0]}-{counts[-1]}'
    return ', '.join(map(str, counts)) or 'none'

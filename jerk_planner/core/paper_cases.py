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
The paper's published numbers for its two planning cases, and our results beside them.

Case A: Tables I-III (a 6-joint arm, degrees, T = 9.1 s). Case B: Tables IV-V (six Stewart
actuators, mm, T = 150 ms).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .planner import evaluate, Plan, plan
from .problem import Problem

CASE_A_INTERVALS = (0.794, 2.412, 2.839, 2.21, 0.845)
#: Table III: time means of |v|, |a|, |j| per joint, deg/s^k.
TABLE_III = {
    'paper': {'velocity': (15.97, 20.35, 26.11, 15.31, 14.17, 19.15),
              'acceleration': (17.46, 18.34, 28.13, 5.33, 11.86, 20.68),
              'jerk': (29.77, 27.13, 46.79, 5.49, 16.33, 35.78)},
    'gasparetto': {'velocity': (16.10, 20.69, 26.42, 15.38, 14.46, 19.50),
                   'acceleration': (17.15, 18.80, 28.52, 5.55, 12.18, 21.39),
                   'jerk': (29.24, 27.68, 47.35, 5.75, 16.38, 36.97)},
}
CASE_B_INITIAL_INTERVALS = (0.025, 0.025, 0.050, 0.025, 0.025)
CASE_B_INTERVALS = (0.023174, 0.034267, 0.036485, 0.035096, 0.021021)
#: Peaks the paper claims for Case B, mm/s^k.
CASE_B_CLAIMS = {'velocity': 51.3, 'acceleration': 2884.7, 'jerk': 154.7}


@dataclass(frozen=True)
class CaseReport:
    """A case solved by us and the paper's intervals evaluated in the same model."""

    ours: Plan
    papers_intervals: Plan

    def means(self, which: str = 'ours') -> dict:
        """Time means of |v|, |a|, |j| per joint over the servo-period samples."""
        samples = getattr(self, which).samples
        return {name: np.mean(np.abs(values), axis=0) for name, values in
                (('velocity', samples.velocities), ('acceleration', samples.accelerations),
                 ('jerk', samples.jerks))}


def case_a(problem: Problem) -> CaseReport:
    return CaseReport(plan(problem), evaluate(problem, CASE_A_INTERVALS))


def case_b(problem: Problem) -> CaseReport:
    return CaseReport(plan(problem, initial_intervals=CASE_B_INITIAL_INTERVALS),
                      evaluate(problem, CASE_B_INTERVALS))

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

"""The dense SQP compiled into the solver cache: the same plans, or none of it (#17)."""
import dataclasses
import logging
import os
from pathlib import Path
import subprocess
import time

from jerk_planner.core.planner import compile_solvers, plan, PlanStatus
from jerk_planner.core.problem import Mode
from jerk_planner.core.problem_file import load_problem
from jerk_planner.core.solvers import compiled, dense_sqp
from jerk_planner.core.solvers.sqp import SolverOptions
import numpy as np
import pytest
from support import smooth_problem

REQUESTS = Path(__file__).parent / 'data' / 'node_requests'
INTERPRETED = SolverOptions(compiled=False)


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    """Give the test a solver cache of its own, and no solver loaded before or after it."""
    monkeypatch.setenv(compiled.CACHE_VARIABLE, str(tmp_path))
    dense_sqp.forget_solvers()
    yield tmp_path
    dense_sqp.forget_solvers()


def _loaded_sizes():
    return {key[0] for key, solver in dense_sqp._loaded.items() if solver is not None}


def test_a_compiled_solver_plans_the_same_to_the_last_bit():
    """Recorded 3-pose requests (5 intervals), min_time and fixed_time near their minimum."""
    problems = [problem for problem in (load_problem(path)
                                        for path in sorted(REQUESTS.glob('request_*.yaml')))
                if problem.interval_count == 5][:8]
    assert len(problems) == 8
    joints = problems[0].joint_count
    assert compile_solvers(joints, [5])[5] in (compiled.CACHED, compiled.COMPILED)
    assert compile_solvers(joints, [5]) == {5: compiled.CACHED}
    dense_sqp.forget_solvers()
    for problem in problems:
        minimum = plan(problem)
        assert minimum.solver == 'dense_sqp' and 5 in _loaded_sizes()
        fixed = dataclasses.replace(problem, mode=Mode.FIXED_TIME,
                                    execution_time=1.02 * minimum.execution_time)
        for compiled_plan, options in ((minimum, problem), (plan(fixed), fixed)):
            interpreted = plan(options, options=INTERPRETED)
            assert compiled_plan.status is PlanStatus.OK
            assert np.array_equal(compiled_plan.intervals, interpreted.intervals)
            assert compiled_plan.objective == interpreted.objective
            assert compiled_plan.iterations == interpreted.iterations


def test_without_a_compiler_the_solver_stays_interpreted(empty_cache, monkeypatch, caplog):
    monkeypatch.setenv('CC', 'no-such-compiler')
    problem = smooth_problem(2, 1.0, joint_count=2)
    with caplog.at_level(logging.WARNING):
        assert compile_solvers(2, [problem.interval_count]) == {
            problem.interval_count: compiled.FAILED}
    assert 'no C compiler (CC=no-such-compiler)' in caplog.text
    assert not any(empty_cache.iterdir())
    assert plan(problem).status is PlanStatus.OK and not _loaded_sizes()


def test_a_stopped_compilation_leaves_nothing_behind(empty_cache):
    """The node stops its compiler when it shuts down: no library, no scratch folder."""
    polls = []
    status = dense_sqp.compile_solver(3, 2, should_stop=lambda: polls.append(1) or True)
    assert status == compiled.FAILED and polls
    assert not any(empty_cache.iterdir())


def test_a_compilation_removes_what_killed_ones_left(empty_cache):
    """A process killed while compiling (SIGKILL) leaves its scratch folder and copy."""
    finished = subprocess.Popen(['true'])
    finished.wait()
    scratch = empty_cache / compiled.SCRATCH
    dead, alive = scratch / f'{finished.pid}-left', scratch / f'{os.getpid()}-busy'
    for folder in (dead, alive):
        folder.mkdir(parents=True)
        (folder / 'functions.c').write_text('')
    copy = empty_cache / f'.dense_sqp_3x2-0.so.{finished.pid}{compiled.PARTIAL}'
    copy.write_bytes(b'')
    assert dense_sqp.compile_solver(3, 2) == compiled.COMPILED
    assert not dead.exists() and not copy.exists()
    assert [path.name for path in scratch.iterdir()] == [alive.name]


def test_libraries_unused_for_a_month_are_removed_at_the_next_compilation(empty_cache):
    problem = smooth_problem(2, 1.0, joint_count=2)
    assert dense_sqp.compile_solver(problem.interval_count, 2) == compiled.COMPILED
    library = dense_sqp._library(problem.interval_count, 2)
    month = compiled.UNUSED_DAYS * 86400
    now = time.time()
    old, recent = empty_cache / 'dense_sqp_9x9-0.so', empty_cache / 'dense_sqp_9x9-1.so'
    old.write_bytes(b'')
    recent.write_bytes(b'')
    for path, age in ((old, month + 60), (recent, month - 60), (library, month + 60)):
        os.utime(path, (now - age, now - age))
    assert plan(problem).solver == 'dense_sqp' and _loaded_sizes()
    assert library.stat().st_mtime > now - 60
    assert dense_sqp.compile_solver(4, 2) == compiled.COMPILED
    assert not old.exists() and recent.exists() and library.exists()


def test_a_damaged_library_is_not_used(empty_cache, caplog):
    problem = smooth_problem(2, 1.0, joint_count=2)
    library = dense_sqp._library(problem.interval_count, 2)
    library.write_bytes(b'not a shared library')
    with caplog.at_level(logging.WARNING):
        result = plan(problem)
    assert f'cannot load {library}' in caplog.text
    assert result.status is PlanStatus.OK and result.solver == 'dense_sqp'
    assert not _loaded_sizes()
    assert np.array_equal(result.intervals, plan(problem, options=INTERPRETED).intervals)

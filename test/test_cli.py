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

"""``jerk-planner plan``: outputs and every bad-input path (one line, non-zero, no traceback)."""
import json
import os
from pathlib import Path
import re
import subprocess
import sys

from jerk_planner.cli import main
from jerk_planner.config_files import config_path
import pytest
import yaml

CASE_A = yaml.safe_load(config_path('gasparetto_6dof.yaml').read_text())


def _write(tmp_path, data, name='problem.yaml'):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def _with(**changes):
    data = json.loads(json.dumps(CASE_A))
    for key, value in changes.items():
        if value is None:
            data.pop(key)
        else:
            data[key] = value
    return data


def test_plan_json_on_case_a(capsys):
    assert main(['plan', str(config_path('gasparetto_6dof.yaml')), '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert data['feasible'] is True
    assert data['execution_time'] == pytest.approx(9.1)
    assert len(data['intervals']) == 5


def test_plan_takes_several_files_and_prints_json_lines_in_order(capsys, monkeypatch):
    import jerk_planner.cli as cli
    calls = []
    prepare, plan = cli.prepare_solvers, cli.plan_problem
    monkeypatch.setattr(cli, 'prepare_solvers', lambda *args: calls.append(('prepare', *args))
                        or prepare(*args))
    monkeypatch.setattr(cli, 'plan_problem', lambda problem: calls.append(
        ('plan', problem.interval_count)) or plan(problem))
    files = [str(config_path(name)) for name in
             ('gasparetto_6dof.yaml', 'stewart_paper.yaml', 'gasparetto_6dof.yaml')]
    assert main(['plan', *files, '--json']) == 1
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3
    plans = [json.loads(line) for line in lines]
    assert [p['problem'] for p in plans] == files
    assert [p['feasible'] for p in plans] == [True, False, True]
    assert plans[0]['objective'] == plans[2]['objective']
    assert all(p['solver'] and isinstance(p['converged'], bool) for p in plans)
    # Each problem's solvers are built before it is solved, as the node builds them.
    assert calls[:2] == [('prepare', 6, [5]), ('plan', 5)]
    assert main(['plan', *files[:2], '--csv', 'x.csv']) == 2
    assert '--csv and --plot take one problem file, got 2' in capsys.readouterr().err


def test_plan_writes_csv_and_plot(tmp_path, capsys):
    csv, png = tmp_path / 'plan.csv', tmp_path / 'plan.png'
    assert main(['plan', str(config_path('gasparetto_6dof.yaml')), '--csv', str(csv),
                 '--plot', str(png)]) == 0
    lines = csv.read_text().splitlines()
    assert lines[0].startswith('time,position_joint_1')
    assert len(lines) == 1 + 9101
    assert png.stat().st_size > 10_000
    assert 'fixed_time T=9.1 s' in capsys.readouterr().out


def test_infeasible_request_exits_1_and_reports_minimum_time(capsys):
    assert main(['plan', str(config_path('stewart_paper.yaml')), '--json']) == 1
    data = json.loads(capsys.readouterr().out)
    assert data['feasible'] is False
    assert data['min_feasible_time'] == pytest.approx(0.508, abs=0.002)
    assert 'jerk limit' in data['message']


BAD_INPUTS = [
    (_with(waypoints=None), r"missing key 'waypoints'"),
    (_with(limits=None), r"missing key 'limits'"),
    (_with(colour='red'), r"unknown key 'colour'"),
    (_with(waypoints=[[1, 2, 3, 4, 5, 6]]), r'waypoints: need at least 2 via points'),
    (_with(waypoints=[[1, 2, 3], [4, 5, 6]]), r'waypoints: each point has 3 values'),
    (_with(waypoints=[[1, 2, 3, 4, 5, 'x'], [1, 2, 3, 4, 5, 6]]),
     r'waypoints: expected numbers'),
    (_with(limits={'velocity': [1] * 6, 'acceleration': [1] * 6, 'jerk': [1, 1, 1, 1, 1, -2]}),
     r'limits.jerk: must be positive, joint 5 is -2'),
    (_with(limits={'velocity': [1] * 5, 'acceleration': [1] * 6, 'jerk': [1] * 6}),
     r'limits: velocity, acceleration and jerk must have one value per joint'),
    (_with(execution_time=0.004), r'execution_time: 0.004 s is shorter than 5 intervals'),
    (_with(execution_time=None), r'execution_time: required for mode fixed_time'),
    (_with(execution_time='fast'), r"execution_time: expected a number, got 'fast'"),
    (_with(mode='quick'), r"mode: unknown mode 'quick'"),
    (_with(boundary={'start_velocity': [1000] * 6}), r'boundary.start_velocity: joint joint_1'),
    (_with(joint_names=['a', 'a', 'b', 'c', 'd', 'e']), r'joint_names: duplicate names'),
    (_with(weights={'time': -1, 'jerk': 1}), r'weights.time: must be finite and >= 0'),
    (_with(waypoints=[[1, 2, 3, 4, 5, 6], [1, 2, 3, 4, 5, 6], [2, 3, 4, 5, 6, 7]]),
     r'waypoints: waypoints 0 and 1 are identical'),
    (_with(execution_time=1.0e9), r'execution_time: 1e\+09 s is beyond max_execution_time 600 s'),
    (_with(execution_time=None, mode='min_time', limits={
        'velocity': [100] * 6, 'acceleration': [100] * 6, 'jerk': [1e-20] * 6}),
     r'min_time: the plan needs T = [\d.e+]+ s, beyond max_execution_time 600 s'),
    (_with(waypoints=[[0, 0, 0, 0, 0, 0], [1e9, 0, 0, 0, 0, 0]]),
     r'waypoints: joint_1 travels 1e\+09 in all, which takes at least 1e\+07 s'),
    (_with(max_execution_time=-1), r'max_execution_time: must be a positive number'),
    ('waypoints: [1, 2\nlimits: {', r'problem.yaml: line \d+, column \d+'),
    ('- just\n- a list\n', r'expected a mapping of keys at the top level'),
]


@pytest.mark.parametrize('content, message', BAD_INPUTS)
def test_bad_input_is_one_line_naming_the_field(tmp_path, capsys, content, message):
    assert main(['plan', str(_write(tmp_path, content))]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert err.startswith('jerk-planner plan: error: ')
    assert re.search(message, err), err


def test_nan_waypoint_names_the_index(tmp_path, capsys):
    text = yaml.safe_dump(CASE_A).replace('- -10', '- .nan', 1)
    assert main(['plan', str(_write(tmp_path, text))]) == 2
    assert 'waypoints: non-finite value at index (0, 0)' in capsys.readouterr().err


def test_unreadable_file(tmp_path, capsys):
    assert main(['plan', str(tmp_path / 'missing.yaml')]) == 2
    assert 'cannot read' in capsys.readouterr().err


def test_console_script_has_no_traceback_on_bad_input(tmp_path):
    script = Path(sys.executable).with_name('jerk-planner')
    done = subprocess.run([str(script), 'plan', str(_write(tmp_path, _with(mode='quick')))],
                          capture_output=True, text=True, env=dict(os.environ), timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip() == (
        "jerk-planner plan: error: mode: unknown mode 'quick', expected one of fixed_time, "
        'min_time, time_jerk')


def _bad_files(tmp_path):
    """Files a careless user passes: not UTF-8, YAML nested 5000 deep, no bag, not a bag."""
    (tmp_path / 'latin1.yaml').write_bytes(b'waypoints: [caf\xe9]\n')
    (tmp_path / 'deep.yaml').write_text('a: ' + '[' * 5000 + ']' * 5000 + '\n')
    (tmp_path / 'empty_bag').mkdir()
    (tmp_path / 'broken.mcap').write_bytes(b'not an mcap file')
    (tmp_path / 'a_file').write_text('')
    (tmp_path / 'a_folder').mkdir()
    return tmp_path


GOOD = str(config_path('gasparetto_6dof.yaml'))
PLATFORM = str(config_path('stewart_platform.yaml'))
POSES = str(config_path('example_poses.yaml'))
VERBS_WITH_BAD_INPUT = [
    (['plan', '{latin1.yaml}'], r'latin1.yaml: not UTF-8 text'),
    (['plan', '{deep.yaml}'], r'deep.yaml: YAML nested too deeply'),
    (['plan', GOOD, '--csv', '{a_folder}'], r'a_folder: Is a directory'),
    (['plan', GOOD, '--plot', '{a_file}/plan.png'], r'a_file: exists and is not a folder'),
    (['plan', GOOD, GOOD, '--csv', 'x.csv'], r'--csv and --plot take one problem file'),
    (['plan-poses', '{deep.yaml}', '--platform', PLATFORM], r'deep.yaml: YAML nested'),
    (['plan-poses', POSES, '--platform', '{latin1.yaml}'], r'latin1.yaml: not UTF-8'),
    (['plan-poses', POSES, '--platform', GOOD], r'platform'),
    (['paper', '--out', '{a_file}'], r'a_file: exists and is not a folder'),
    (['demo', '--out', '{a_file}'], r'a_file/\S+: Not a directory'),
    (['experiment', '--out', '{a_file}'], r'a_file: exists and is not a folder'),
    (['replay', '{empty_bag}', '--params-file', PLATFORM], r'no .mcap file in the bag'),
    (['replay', '{broken.mcap}', '--params-file', '{deep.yaml}'], r'deep.yaml: YAML nested'),
    (['analyze', '{broken.mcap}'], r'broken.mcap: not a readable MCAP file'),
    (['analyze', '{empty_bag}', '--platform', '{latin1.yaml}'], r'latin1.yaml: not UTF-8'),
    (['recover', '{broken.mcap}'], r'broken.mcap: not a readable MCAP file'),
    (['recover', '{empty_bag}'], r'no .mcap file in the bag'),
]


@pytest.mark.parametrize('argv, message', VERBS_WITH_BAD_INPUT,
                         ids=[' '.join(a[:2]) for a, _ in VERBS_WITH_BAD_INPUT])
def test_every_verb_turns_bad_input_into_one_line(tmp_path, capsys, monkeypatch, argv, message):
    folder = _bad_files(tmp_path)
    monkeypatch.chdir(folder)
    names = {f'{{{p.name}}}': str(p) for p in folder.iterdir()}
    argv = [next((arg.replace(k, v) for k, v in names.items() if k in arg), arg)
            for arg in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err, err
    assert err.startswith(f'jerk-planner {argv[0]}: error: ')
    assert re.search(message, err), err
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ['latin1.yaml', 'deep.yaml', 'empty_bag', 'broken.mcap', 'a_file', 'a_folder'])


def test_compile_solvers_compiles_once_then_finds_them_cached(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv('JERK_PLANNER_CACHE', str(tmp_path))
    argv = ['compile-solvers', '--joints', '2', '--intervals', '3']
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert '3 intervals, 2 joints: compiled' in out and f'solver cache: {tmp_path}' in out
    assert main(argv) == 0
    assert '3 intervals, 2 joints: cached' in capsys.readouterr().out
    monkeypatch.setenv('CC', 'no-such-compiler')
    assert main(['compile-solvers', '--joints', '2', '--intervals', '4']) == 1
    assert '4 intervals, 2 joints: failed' in capsys.readouterr().out
    assert len(list(tmp_path.iterdir())) == 1


@pytest.mark.parametrize('argv, message', [
    (['--joints', '0'], "--joints: expected a joint count of at least 1, got '0'"),
    (['--intervals', '2'], '--intervals: expected counts of at least 3 (two via points)'),
    (['--intervals', '5-x'], "--intervals: expected FIRST-LAST or one count, got '5-x'"),
    (['--intervals', '8-5'], "FIRST <= LAST, got '8-5'"),
])
def test_compile_solvers_names_a_bad_argument(capsys, argv, message):
    with pytest.raises(SystemExit) as stopped:
        main(['compile-solvers', *argv])
    assert stopped.value.code == 2 and message in capsys.readouterr().err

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

"""``jerk-planner``: plan trajectories from problem files and reproduce the paper's cases."""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time

import numpy as np

from . import thread_policy
from .bags.bag import BagError
from .bags.bag_analysis import COMMAND_TOPIC, FEEDBACK_TOPIC
from .config_files import config_path
from .core import paper_cases
from .core.node_requests import POSE_COUNTS, TAKEOVER_RANGE
from .core.planner import compile_solvers, plan as plan_problem, prepare_solvers
from .core.poses import load_platform, load_pose_problem
from .core.problem import LIMIT_NAMES, ProblemError
from .core.problem_file import load_problem
from .core.solvers.compiled import cache_directory
from .core.stewart import KinematicsError
from .tables import table


class CommandError(Exception):
    """A command cannot go on; the message is printed as one line."""


def _write_csv(plan, path):
    samples = plan.samples
    names = plan.problem.joint_names
    kinds = ('position', 'velocity', 'acceleration', 'jerk')
    header = ['time'] + [f'{kind}_{name}' for kind in kinds for name in names]
    data = np.column_stack([samples.times, samples.positions, samples.velocities,
                            samples.accelerations, samples.jerks])
    np.savetxt(path, data, delimiter=',', header=','.join(header), comments='', fmt='%.10g')


def _print_plan(plan):
    print(plan.message)
    print(f'status {plan.status.value}, T = {plan.execution_time:.6g} s, '
          f'objective {plan.objective:.6g}, from {plan.solver} '
          f'({"converged" if plan.converged else "not converged"}) after '
          f'{plan.iterations} solver iterations in all, '
          f'{plan.solve_time_s * 1e3:.1f} ms')
    print('intervals [s]: ' + ', '.join(f'{h:.6g}' for h in plan.intervals))
    rows = []
    for j, name in enumerate(plan.problem.joint_names):
        rows.append([name] + [f'{plan.peaks.values[k, j]:.5g} ({plan.peaks.ratios[k, j]:.3f})'
                              for k in range(3)] + list(np.round(plan.virtual_points[j], 6)))
    print(table(['joint', 'max |v| (ratio)', 'max |a| (ratio)', 'max |j| (ratio)',
                 'virtual 1', 'virtual 2'], rows))


def _emit(plan, args, unit='unit', source=None):
    if args.csv:
        _write_csv(plan, args.csv)
    if args.plot:
        from .plotting import plot_plan
        plot_plan(plan, args.plot, unit=unit)
    if args.json:
        print(json.dumps({'problem': source, **plan.to_dict()} if source else plan.to_dict()))
    else:
        if source:
            print(f'== {source}')
        _print_plan(plan)
    return 0 if plan.feasible else 1


def command_plan(args):
    """
    Plan every problem file in turn, in one process (with ``--json``, JSON Lines).

    Each problem's casadi solvers are built before it is solved, as the planner node builds
    them at start-up, so ``solve_time_s`` is the time a request of that size takes there.
    Exits 1 if any plan is infeasible.
    """
    if len(args.problem) > 1 and (args.csv or args.plot):
        raise CommandError('--csv and --plot take one problem file, got '
                           f'{len(args.problem)}')
    problems = [load_problem(path) for path in args.problem]
    status = 0
    for path, problem in zip(args.problem, problems):
        prepare_solvers(problem.joint_count, [problem.interval_count])
        status = max(status, _emit(plan_problem(problem), args,
                                   source=path if len(problems) > 1 else None))
    return status


def _interval_counts(text: str) -> range:
    first, _, last = text.partition('-')
    try:
        counts = range(int(first), int(last or first) + 1)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected FIRST-LAST or one count, got {text!r}')
    if not counts or counts.start < 3:
        raise argparse.ArgumentTypeError('expected counts of at least 3 (two via points), '
                                         f'FIRST <= LAST, got {text!r}')
    return counts


def _joint_count(text: str) -> int:
    try:
        count = int(text)
    except ValueError:
        count = 0
    if count < 1:
        raise argparse.ArgumentTypeError(f'expected a joint count of at least 1, got {text!r}')
    return count


def command_compile_solvers(args):
    """Compile the dense SQP of each size unless it is cached; exit 1 if one failed."""
    status = 0
    for count in args.intervals:
        started = time.perf_counter()
        result = compile_solvers(args.joints, [count]).get(count, 'not solved by the dense SQP')
        print(f'{count} intervals, {args.joints} joints: {result} '
              f'({time.perf_counter() - started:.1f} s)', flush=True)
        status = max(status, int(result == 'failed'))
    print(f'solver cache: {cache_directory()}')
    return status


def command_plan_poses(args):
    problem = load_pose_problem(args.poses, load_platform(args.platform))
    return _emit(plan_problem(problem), args, unit='m')


def command_demo(args):
    from . import demo
    return demo.main(args.out)


def command_experiment(args):
    from . import experiment
    return experiment.main(args.out)


def command_replay(args):
    from .bags.replay import replay
    from datetime import datetime, timezone
    out = args.out or Path('runs') / f'replay-{datetime.now(timezone.utc):%Y%m%dT%H%M%SZ}'
    print(f'replayed into {replay(args.bag, args.params_file, out)}')
    return 0


def command_recover(args):
    from .bags.bag import mcap_file, recover_bag
    source = mcap_file(args.bag)
    folder = source.parent.resolve()
    out = Path(args.out) if args.out else folder.with_name(f'{folder.name}_recovered')
    print(f'recovered into {recover_bag(args.bag, out)}')
    return 0


def command_analyze(args):
    """
    Analyse a mock servo bag, or a platform's command + feedback bag (README, "Analysis").

    A bag without the mock servo's topics, or any of the feedback options, is read as a
    platform's: the planner's JointTrajectory and the drives' JointState.
    """
    from .bags.bag_analysis import analyze_bag, comparison_text, dump_json, is_servo_bag
    from .core.planner_settings import PlannerSettings
    from .core.poses import ros_parameters
    from .core.problem_file import read_yaml
    geometry = load_platform(args.platform)
    limits = None
    if args.params_file:
        limits = PlannerSettings.from_parameters(ros_parameters(read_yaml(
            args.params_file))).limits
    chosen = (args.command_topic, args.feedback_topic, args.use_receive_time, limits)

    def analysis(bag):
        if not any(chosen) and is_servo_bag(bag):
            return analyze_bag(bag, geometry)
        return analyze_bag(bag, geometry, feedback={
            'command_topic': args.command_topic or COMMAND_TOPIC,
            'feedback_topic': args.feedback_topic or FEEDBACK_TOPIC,
            'use_receive_time': args.use_receive_time, 'limits': limits})
    analyses = [analysis(args.bag)]
    if args.compare:
        analyses.append(analysis(args.compare))
    if args.plot:
        from .plotting import plot_analysis
        plot_analysis(analyses, args.plot)
    if args.json:
        print(dump_json(analyses))
    else:
        for analysis in analyses:
            print(analysis.text())
        if len(analyses) == 2:
            print(comparison_text(*analyses))
    return 0


def command_record_requests(args):
    """Write the node's own minimum-time problems (:mod:`.core.node_requests`) as files."""
    import yaml
    from .core.node_requests import roll_requests
    from .core.planner_settings import PlannerSettings
    from .core.poses import ros_parameters
    from .core.problem_file import problem_to_mapping, read_yaml
    settings = PlannerSettings.from_parameters(ros_parameters(read_yaml(args.params_file)))
    if settings.platform is None:
        raise CommandError(f'{args.params_file}: has no platform.* parameters to turn the '
                           'roll poses into strokes')
    takeover, poses = tuple(args.takeover), tuple(args.poses)
    if not 0 <= takeover[0] <= takeover[1]:
        raise CommandError(f'--takeover: need 0 <= FIRST <= LAST, got {takeover[0]:g} '
                           f'{takeover[1]:g}')
    if not 1 <= poses[0] <= poses[1]:
        raise CommandError(f'--poses: need 1 <= FEWEST <= MOST, got {poses[0]} {poses[1]}')
    defaults = {'takeover': TAKEOVER_RANGE, 'poses': POSE_COUNTS}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    problems = roll_requests(settings, args.count, args.seed, takeover, poses)
    options = ''.join(f' --{name} {values[0]:g} {values[1]:g}' for name, values in (
        ('takeover', takeover), ('poses', poses)) if values != defaults[name])
    for index, problem in enumerate(problems):
        path = out / f'request_{index:03d}.yaml'
        path.write_text(f'# jerk-planner record-requests --seed {args.seed}{options}, request '
                        f'{index}\n' + yaml.safe_dump(problem_to_mapping(problem),
                                                      sort_keys=False,
                                                      default_flow_style=None),
                        encoding='utf-8')
    print(f'wrote {len(problems)} problems to {out}')
    return 0


def _case_a_rows(report):
    rows = [['A', 'intervals h [s]', ', '.join(f'{h:g}' for h in paper_cases.CASE_A_INTERVALS),
             ', '.join(f'{h:.3f}' for h in report.ours.intervals)],
            ['A', 'jerk integral [deg²/s⁵]', f'{report.papers_intervals.objective:.1f} '
             '(paper h in our model)', f'{report.ours.objective:.1f}'],
            ['A', 'all limits hold', report.papers_intervals.feasible, report.ours.feasible]]
    ours = report.means('ours')
    for name in LIMIT_NAMES:
        paper = paper_cases.TABLE_III['paper'][name]
        rows.append(['A', f'Table III mean |{name[0]}| per joint',
                     ', '.join(f'{v:.2f}' for v in paper),
                     ', '.join(f'{v:.2f}' for v in ours[name])])
    return rows


def _case_b_rows(report):
    claims = paper_cases.CASE_B_CLAIMS
    evaluated = report.papers_intervals.peaks.values.max(axis=1)
    rows = [['B', 'T = 150 ms feasible', 'yes (claimed)', report.ours.feasible],
            ['B', 'intervals h [ms]', ', '.join(f'{h * 1e3:g}' for h in
                                                paper_cases.CASE_B_INTERVALS),
             ', '.join(f'{h * 1e3:.3f}' for h in report.ours.intervals) + ' (least peak)']]
    ours_peaks = report.ours.peaks.values.max(axis=1)
    for k, name in enumerate(LIMIT_NAMES):
        rows.append(['B', f'max |{name[0]}| [mm/s^{k + 1}]', f'{claims[name]:g}',
                     f'{evaluated[k]:.1f} at paper h; {ours_peaks[k]:.1f} at ours'])
    rows.append(['B', 'minimum feasible T [s]', '-', f'{report.ours.min_feasible_time:.4f}'])
    return rows


def command_paper(args):
    report_a = paper_cases.case_a(load_problem(config_path('gasparetto_6dof.yaml')))
    report_b = paper_cases.case_b(load_problem(config_path('stewart_paper.yaml')))
    if args.json:
        print(json.dumps({'case_a': report_a.ours.to_dict(),
                          'case_a_paper_intervals': report_a.papers_intervals.to_dict(),
                          'case_b': report_b.ours.to_dict(),
                          'case_b_paper_intervals': report_b.papers_intervals.to_dict()}))
    else:
        print(table(['case', 'quantity', 'paper', 'ours'],
                    _case_a_rows(report_a) + _case_b_rows(report_b)))
        print(f'\nCase B: {report_b.ours.message}')
    if args.out:
        from .plotting import plot_plan
        out = Path(args.out)
        plot_plan(report_a.ours, out / 'case_a.png', 'Case A (paper Tables I-II), T = 9.1 s',
                  unit='deg')
        plot_plan(report_b.ours, out / 'case_b.png',
                  'Case B (paper Tables IV-V) at T = 150 ms: infeasible, least-peak h',
                  unit='mm')
        if not args.json:
            print(f'plots: {out / "case_a.png"}, {out / "case_b.png"}')
    return 0 if report_a.ours.feasible and not report_b.ours.feasible else 1


def _output_options(parser):
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object a plan, one a line')
    parser.add_argument('--plot', metavar='PNG', help='write a plot of the plan')
    parser.add_argument('--csv', metavar='CSV', help='write the servo-period samples')


def build_parser():
    parser = argparse.ArgumentParser(prog='jerk-planner', description=__doc__)
    commands = parser.add_subparsers(dest='command', required=True)
    plan = commands.add_parser('plan', help='plan joint-space problem files')
    plan.add_argument('problem', nargs='+',
                      help='problem YAML (README, "Problem files"); several are planned in '
                           'turn, with --json one JSON object per line')
    _output_options(plan)
    plan.set_defaults(run=command_plan)
    poses = commands.add_parser('plan-poses', help='plan a Cartesian path of platform poses')
    poses.add_argument('poses', help='pose YAML (README, "Pose files")')
    poses.add_argument('--platform', required=True, metavar='YAML',
                       help='platform parameter file, e.g. config/stewart_platform.yaml')
    _output_options(poses)
    poses.set_defaults(run=command_plan_poses)
    paper = commands.add_parser('paper', help="the paper's Cases A and B against our results")
    paper.add_argument('--json', action='store_true')
    paper.add_argument('--out', metavar='DIR', help='write the plots here')
    paper.set_defaults(run=command_paper)
    demo = commands.add_parser('demo', help='the planner and mock servo nodes end to end')
    demo.add_argument('--out', default='runs/demo', help='folder for the run (default runs/demo)')
    demo.set_defaults(run=command_demo)
    experiment = commands.add_parser('experiment', help="the paper's tracking experiment")
    experiment.add_argument('--out', default='runs/experiment', help='folder for bags and plot')
    experiment.set_defaults(run=command_experiment)
    replay = commands.add_parser('replay', help="plan a bag's waypoints again, in process")
    replay.add_argument('bag', help='a servo bag with recorded waypoints')
    replay.add_argument('--params-file', required=True, metavar='YAML',
                        help='planner parameters, e.g. config/stewart_platform.yaml')
    replay.add_argument('--out', metavar='DIR', help='folder of the new bag')
    replay.set_defaults(run=command_replay)
    analyze = commands.add_parser('analyze', help='tracking error and peaks of a servo bag, '
                                  "or of a platform's command and feedback")
    analyze.add_argument('bag', help='bag directory or .mcap file')
    analyze.add_argument('--compare', metavar='BAG', help='a second bag, side by side')
    analyze.add_argument('--plot', metavar='PNG', help='write a multi-panel plot')
    analyze.add_argument('--json', action='store_true', help='print one JSON object')
    analyze.add_argument('--platform', default=str(config_path('stewart_platform.yaml')),
                         metavar='YAML', help='platform geometry for the pose error')
    analyze.add_argument('--command-topic', metavar='TOPIC',
                         help="a platform bag: the planner's trajectory_msgs/JointTrajectory "
                              f'(default {COMMAND_TOPIC})')
    analyze.add_argument('--feedback-topic', metavar='TOPIC',
                         help="a platform bag: the drives' sensor_msgs/JointState "
                              f'(default {FEEDBACK_TOPIC})')
    analyze.add_argument('--use-receive-time', action='store_true',
                         help='time the feedback by when the bag received it (drivers that '
                              'leave header stamps at 0)')
    analyze.add_argument('--params-file', metavar='YAML',
                         help='planner parameters for the limits, when the bag has no '
                              '/diagnostics with them')
    analyze.set_defaults(run=command_analyze)
    recover = commands.add_parser('recover', help='finalise the readable part of a bag whose '
                                  'writer was killed (for rosbags and ros2 bag)')
    recover.add_argument('bag', help='bag directory or .mcap file')
    recover.add_argument('--out', metavar='DIR', help='folder of the new bag (default: '
                         '<bag>_recovered beside it)')
    recover.set_defaults(run=command_recover)
    compiling = commands.add_parser('compile-solvers', help='compile the dense SQP of these '
                                    'sizes into the solver cache (the planner node does it '
                                    'in the background at its first start)')
    compiling.add_argument('--joints', type=_joint_count, default=6,
                           help='joint count (default 6)')
    compiling.add_argument('--intervals', type=_interval_counts, default=range(3, 9),
                           metavar='FIRST-LAST',
                           help="interval counts (default 3-8, the planner node's)")
    compiling.set_defaults(run=command_compile_solvers)
    record = commands.add_parser('record-requests', help="write the planner node's own "
                                 'minimum-time problems of seeded roll requests as files')
    record.add_argument('--params-file', default=str(config_path('stewart_platform.yaml')),
                        metavar='YAML', help='planner parameters with a platform')
    record.add_argument('--count', type=int, default=200, help='requests (default 200)')
    record.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    record.add_argument('--takeover', type=float, nargs=2, default=TAKEOVER_RANGE,
                        metavar=('FIRST', 'LAST'),
                        help='each request takes over between these times after the '
                             'previous plan started, s (default %(default)s)')
    record.add_argument('--poses', type=int, nargs=2, default=POSE_COUNTS,
                        metavar=('FEWEST', 'MOST'),
                        help='poses per request (default %(default)s)')
    record.add_argument('--out', required=True, metavar='DIR', help='folder for the files')
    record.set_defaults(run=command_record_requests)
    return parser


def main(argv=None):
    thread_policy.apply()
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except BrokenPipeError:
        sys.stderr.close()
        return 0
    except (ProblemError, KinematicsError, CommandError, BagError) as error:
        print(f'jerk-planner {args.command}: error: {error}', file=sys.stderr)
        return 2
    except OSError as error:
        reason = ('exists and is not a folder' if isinstance(error, FileExistsError)
                  else error.strerror or error)
        print(f'jerk-planner {args.command}: error: {error.filename or ""}: {reason}',
              file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())

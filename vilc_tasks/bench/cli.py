"""``vilc-bench`` / ``python -m vilc_tasks.bench``: run a profile and print its leaderboard.

Examples::

    vilc-bench                                   # the "quick" profile -> results/quick/
    vilc-bench --profile full --seeds 0 1 2
    vilc-bench --tasks Push FallingObject --agents stiff,force_scheduled
    vilc-bench --backend maniskill               # the same on ManiSkill / SAPIEN
    vilc-bench --profile parity                  # baselines on both simulators, side by side
    vilc-bench --report-only --out results/quick # rebuild CSV / Markdown / plots
    vilc-bench --profile quick --jobs 4          # 4 local worker processes
    vilc-bench --profile thesis --executor ray --address head:6379
    vilc-bench --profile thesis --estimate --jobs 16   # entries, process-hours, wall time
    vilc-bench --profile reference               # the three experiments -> leaderboard/reference/
    vilc-bench --profile reference --rerun stiff Push 0   # one recorded entry again, and how far it lands
    vilc-bench --profile reference --rerun-each  # one entry per agent again, listed in the leaderboards
    vilc-bench --profile quick --tensorboard tb  # also TensorBoard logs of every learner's training
    vilc-bench --profile quick --video videos    # also an MP4 of each entry's first evaluation episode

The profiles and groups are those of the installed catalogs (:data:`~vilc_tasks.bench.profiles.PROFILES`:
the study's, :mod:`vilc_tasks.study.profiles`, and any other distribution's).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import List, Optional, Sequence

from vilc_tasks.agents.registry import agent_names, agents_where
from vilc_tasks.bench.driver import REDO_CHOICES, rerun_entry, run_benchmark
from vilc_tasks.bench.estimate import estimate, format_estimate, format_progress
from vilc_tasks.bench.estimate import progress as run_progress
from vilc_tasks.bench.executors import DEFAULT_MAX_RETRIES, EXECUTORS, ExecutorError, check_address
from vilc_tasks.bench.plans import tensorboard_logs, videos
from vilc_tasks.bench.profiles import GROUPS, PROFILES, Profile, get_profile
from vilc_tasks.bench.records import MODEL_DIR, RESULTS_FILE, read_records
from vilc_tasks.bench.report import update_readme, write_group_report, write_report
from vilc_tasks.bench.reruns import rerun_each
from vilc_tasks.bench.tasks import registered_tasks, resolve_task_id


def _split(values: Optional[Sequence[str]]) -> Optional[List[str]]:
    """Accept both ``--agents a b`` and ``--agents a,b``."""
    if values is None:
        return None
    return [v for value in values for v in value.split(",") if v]


def _seeds(values: Optional[Sequence[str]]) -> Optional[List[int]]:
    items = _split(values)
    if items is None:
        return None
    try:
        return [int(v) for v in items]
    except ValueError:
        raise ValueError(f"--seeds takes integers, got {items}") from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vilc-bench",
        description="Run VILC agents x tasks x seeds, then write results.csv, leaderboard.md and plots.",
    )
    parser.add_argument("--profile", default="quick",
                        help=f"benchmark profile, one of: {', '.join(PROFILES)}; or a group of them, one of: "
                             f"{', '.join(GROUPS)} (default: quick)")
    parser.add_argument("--tasks", nargs="+", metavar="TASK",
                        help="task ids or short names (e.g. Push), replacing the profile's")
    parser.add_argument("--agents", nargs="+", metavar="AGENT", help="agent names, replacing the profile's")
    parser.add_argument("--seeds", nargs="+", metavar="SEED", help="training seeds, replacing the profile's")
    parser.add_argument("--episodes", type=int, metavar="N", help="evaluation episodes per (agent, task, seed)")
    parser.add_argument("--budget", type=int, metavar="N",
                        help="training budget per (agent, task, seed) for every agent, replacing the profile's "
                             "per-agent budgets: env steps, or whole episodes for an agent whose options say "
                             "budget_unit='episodes'")
    parser.add_argument("--backend", nargs="+", metavar="BACKEND",
                        help="simulator backend(s), replacing the profile's: robosuite, maniskill, or both "
                             "(then the report has a parity table)")
    parser.add_argument("--jobs", type=int, metavar="N",
                        help="run entries in N local worker processes (default: one after another in this "
                             "process; --jobs 1 is the same); with --executor ray: the local cluster's CPUs")
    parser.add_argument("--executor", metavar="NAME",
                        help=f"where entries run, one of: {', '.join(EXECUTORS)} (default: inprocess, or local "
                             "with --jobs N > 1)")
    parser.add_argument("--address", metavar="ADDR",
                        help="Ray cluster to join (host:port, ray://host:port or auto; default: start a local "
                             "cluster). The output folder must be on storage every node reads and writes")
    parser.add_argument("--retries", type=int, default=DEFAULT_MAX_RETRIES, metavar="N",
                        help=f"times an entry whose worker died is started again before it is recorded as "
                             f"failed (default {DEFAULT_MAX_RETRIES})")
    parser.add_argument("--planner-cpus", "--torch-threads", dest="planner_cpus", type=int, metavar="N",
                        help=f"CPUs (torch and BLAS threads) of each {' / '.join(agents_where('planner'))} entry "
                             "(default 1; every other entry takes one: on 2 cores shared with the simulator one thread "
                             "was measured 5x faster than two)")
    parser.add_argument("--estimate", action="store_true",
                        help="calibrate the env and agents on this machine, print the entries, process-hours "
                             "per agent and task and the wall time at --jobs workers, then exit")
    parser.add_argument("--out", type=Path, metavar="DIR", help="output folder (default: results/<profile>/)")
    parser.add_argument("--tensorboard", type=Path, metavar="DIR",
                        help="write TensorBoard logs of every learning agent's training (episode returns, model "
                             "losses, ...) to DIR/<profile>/<agent>-<task>-seed<seed>; the records do not change")
    parser.add_argument("--video", type=Path, metavar="DIR",
                        help="write an MP4 of each entry's first evaluation episode, replayed with the trained agent "
                             "and the stiffness drawn in, to DIR/<profile>/<agent>-<task>-seed<seed>.mp4 (robosuite: "
                             "offscreen EGL; ManiSkill: SAPIEN); the records do not change")
    parser.add_argument("--fresh", action="store_true", help="move existing results aside instead of resuming")
    parser.add_argument("--redo", choices=REDO_CHOICES, metavar="WHICH",
                        help="run done entries again, the new records superseding the old: 'uncoded' those whose "
                             "record names no code (made before records carried their commit), 'all' every selected "
                             "entry this unmodified commit has not recorded (narrow it with --agents/--tasks/--seeds)")
    parser.add_argument("--report-only", action="store_true", help="only rebuild the report from existing results")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG stiffness-profile plots")
    parser.add_argument("--fail-fast", action="store_true",
                        help="stop at the first failing entry instead of recording it")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    parser.add_argument("--list", action="store_true", help="list profiles, agents and registered tasks, then exit")
    parser.add_argument("--readme", type=Path, metavar="FILE",
                        help="with a group: also rewrite the results block of FILE (between "
                             "'<!-- results:start -->' and '<!-- results:end -->') from the group's results")
    parser.add_argument("--rerun", nargs=3, metavar=("AGENT", "TASK", "SEED"),
                        help="run one recorded entry of the output folder again and report how far it lands "
                             "from the recorded one (a group's member profile is found from the agent and task)")
    parser.add_argument("--rerun-each", action="store_true",
                        help="run one recorded entry per agent (its fastest) again, append how far each lands to "
                             "<out>/reruns.jsonl and list them in the profile's leaderboard; entries rerun before "
                             "at the same commit are skipped")
    parser.add_argument("--rerun-max-minutes", type=float, default=30.0, metavar="M",
                        help="with --rerun-each: leave out an agent whose fastest entry took more than M minutes "
                             "(default 30; the leaderboard says so)")
    return parser


def _print_list() -> None:
    print("profiles:")
    for p in PROFILES.values():
        print(f"  {p.name:15s} {p.description}")
    print("groups:")
    for name, members in GROUPS.items():
        print(f"  {name:15s} {', '.join(members)} (into leaderboard/{name}/<profile>/)")
    print("agents:  " + ", ".join(agent_names()))
    tasks = registered_tasks()
    print("tasks:   " + (", ".join(tasks) if tasks else "(none registered)"))


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point; returns the exit status (0 ok, 1 some entries failed, 2 usage error)."""
    args = build_parser().parse_args(argv)
    if args.list:
        _print_list()
        return 0
    for flag, value in (("--planner-cpus", args.planner_cpus), ("--jobs", args.jobs)):
        if value is not None and value < 1:
            print(f"vilc-bench: error: {flag} must be >= 1, got {value}", file=sys.stderr)
            return 2
    if args.executor is not None and args.executor not in EXECUTORS:
        print(f"vilc-bench: error: unknown executor {args.executor!r}; valid executors are: "
              f"{', '.join(EXECUTORS)}", file=sys.stderr)
        return 2
    if args.address is not None and args.executor != "ray":
        print("vilc-bench: error: --address needs --executor ray", file=sys.stderr)
        return 2
    if args.address is not None:
        try:
            check_address(args.address)
        except ExecutorError as exc:
            print(f"vilc-bench: error: {exc}", file=sys.stderr)
            return 2
    if args.retries < 0:
        print(f"vilc-bench: error: --retries must be >= 0, got {args.retries}", file=sys.stderr)
        return 2
    if args.rerun is not None:
        return _rerun(args)
    if args.rerun_each:
        return _rerun_each(args)
    if args.readme is not None and args.profile not in GROUPS:
        print(f"vilc-bench: error: --readme needs a group profile, one of: {', '.join(GROUPS)}", file=sys.stderr)
        return 2
    try:
        if args.profile in GROUPS:
            names, top = GROUPS[args.profile], args.out or Path("leaderboard") / args.profile
        else:
            names, top = (args.profile,), None
        failed, reports, members = 0, [], []
        for name in names:
            profile = get_profile(name).with_overrides(
                tasks=_split(args.tasks), agents=_split(args.agents), seeds=_seeds(args.seeds),
                eval_episodes=args.episodes, train_budget=args.budget, backends=_split(args.backend),
                planner_cpus=args.planner_cpus,
            )
            out_dir = top / name if top is not None else args.out or Path("results") / profile.name
            if args.estimate:
                _print_estimate(profile, out_dir, args.jobs or 1, progress=not args.no_progress)
                continue
            if not args.report_only:
                with tensorboard_logs(args.tensorboard), videos(args.video):
                    summary = run_benchmark(profile, out_dir, fresh=args.fresh, fail_fast=args.fail_fast,
                                            progress=not args.no_progress, executor=args.executor, jobs=args.jobs,
                                            address=args.address, max_retries=args.retries,
                                            redo=args.redo)
                failed += len(summary.failed)
                print(f"{name}: ran {summary.ran} entries, {summary.resumed} already done, "
                      f"{len(summary.not_applicable)} agent-task pairs not applicable, {len(summary.failed)} failed "
                      f"({summary.executor} executor, {summary.wall_time_s:.0f} s)")
            members.append(profile)
            if top is None:
                reports.append(write_report(out_dir, title=f"vilc-bench leaderboard: {profile.name}",
                                            plots=not args.no_plots, profile=profile))
        if args.estimate:
            return 0
        if top is not None:
            group_page = write_group_report(top, members, f"vilc-bench leaderboard: {args.profile}",
                                            plots=not args.no_plots)
            print(f"group leaderboard: {group_page}")
            if args.readme is not None:
                link = os.path.relpath(group_page, Path(args.readme).resolve().parent)
                print(f"results block: {update_readme(args.readme, top, members, link=Path(link).as_posix())}")
            return 1 if failed else 0
    except ExecutorError as exc:
        print(f"vilc-bench: error: {exc}", file=sys.stderr)
        return 2
    except (KeyError, ValueError, FileNotFoundError) as exc:
        print(f"vilc-bench: error: {exc}", file=sys.stderr)
        return 2
    for report in reports:
        _print_report(report)
    return 1 if failed else 0


def _rerun(args: argparse.Namespace) -> int:
    agent, task, seed = args.rerun
    try:
        names = GROUPS.get(args.profile, (args.profile,))
        task_id = resolve_task_id(task)
        fits = [n for n in names if agent in get_profile(n).agents
                and resolve_task_id(task_id) in {resolve_task_id(t) for t in get_profile(n).tasks}]
        if not fits:
            raise ValueError(f"no profile of {args.profile!r} runs {agent} on {task_id} (profiles: {', '.join(names)})")
        name = fits[0]
        top = args.out or (Path("leaderboard") / args.profile if args.profile in GROUPS else Path("results") / name)
        out_dir = top / name if args.profile in GROUPS else top
        with tensorboard_logs(args.tensorboard), videos(args.video):
            result = rerun_entry(get_profile(name), out_dir, agent, task_id, _seeds([seed])[0])
    except (KeyError, ValueError, FileNotFoundError) as exc:
        print(f"vilc-bench: error: {exc}", file=sys.stderr)
        return 2
    d, rec = result["difference"], result["recorded"]
    print(f"{agent} | {task_id} | seed {seed} ({name}, {out_dir}):")
    print(f"  recorded return {rec['return_mean']:.6g} (finished {rec.get('finished_at', '?')} on "
          f"{rec.get('host', '?')}), rerun {result['rerun']['return_mean']:.6g}")
    print(f"  difference of the mean return {d['return_mean']:.3g} ({d['return_mean_relative']:.2e} relative); "
          f"largest episode difference {d['episode_return_max']:.3g}")
    for metric, value in sorted(d["metrics"].items()):
        print(f"  {metric}: {value:.3g}")
    return 0


def _rerun_each(args: argparse.Namespace) -> int:
    names = GROUPS.get(args.profile, (args.profile,))
    top = args.out or (Path("leaderboard") / args.profile if args.profile in GROUPS else Path("results") / names[0])
    say = None if args.no_progress else (lambda msg: print(msg, flush=True))
    try:
        for name in names:
            out_dir = top / name if args.profile in GROUPS else top
            profile = get_profile(name)
            with videos(args.video):
                done = rerun_each(profile, out_dir, args.rerun_max_minutes, progress=say)
            for rec in done:
                if rec["status"] == "ok":
                    d = rec["difference"]
                    print(f"{name}: {rec['agent']} | {rec['task']} | seed {rec['seed']}: recorded "
                          f"{rec['recorded']['return_mean']:.6g}, rerun {rec['rerun']['return_mean']:.6g} "
                          f"(difference {d['return_mean']:.3g}, {d['return_mean_relative']:.1e} relative)")
                else:
                    print(f"{name}: {rec['agent']}: not rerun, {rec['reason']}")
            _print_report(write_report(out_dir, title=f"vilc-bench leaderboard: {name}", plots=not args.no_plots,
                                       profile=profile))
    except (KeyError, ValueError, FileNotFoundError) as exc:
        print(f"vilc-bench: error: {exc}", file=sys.stderr)
        return 2
    return 0


def _print_estimate(profile: Profile, out_dir: Path, workers: int, progress: bool) -> None:
    """The estimate of ``profile``; with a results file in ``out_dir``, also what is left of it."""
    est = estimate(profile, progress=progress)
    print(format_estimate(est, workers))
    records = read_records(out_dir / RESULTS_FILE)
    if records:
        print(f"\n{out_dir / RESULTS_FILE}:")
        print(format_progress(run_progress(est, records, out_dir / MODEL_DIR), workers))


def _print_report(report) -> None:
    print(f"leaderboard: {report.markdown_path}")
    print(f"all records: {report.csv_path}")
    for path in report.plot_paths.values():
        print(f"plot:        {path}")
    print()
    print(report.markdown)

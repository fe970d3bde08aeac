"""Why MPVIC loses to a tuned constant on CartesianCompliance: the planner, the model, the chatter.

Runs variants of MPVIC's controller on ch. 11 task a (CartesianCompliance, evaluation pushes), or
with ``--task`` on another ch. 11 task (its model then transferred, as on the leaderboard), on
the reference leaderboard's own evaluation episodes (``--episodes`` first reset seeds of each
training seed, the oracle's) and sets each against the recorded ``tuned`` constant and
``oracle`` on the same episodes, paired by seed:

- ``penn-fast``: MPVIC as recorded (the seed's learnt PENN from ``models/``, fast planner);
- ``penn-thesis``: the same model, the thesis's planner (population 200, 10 iterations, 20 particles);
- ``analytic-fast`` / ``analytic-thesis``: MPC with the analytic impedance model - the closed
  loop the controller is designed to give, a 1 kg point mass per axis with critical damping -
  in place of the PENN: no model learning left, but not the arm's exact dynamics either (the
  controller senses the push one physics step late, and the arm is no point mass);
- ``*-avg<a>``: the planner holds an exponential average of the sensed push (``force_smoothing=a``)
  instead of the last reading, which repeats a noise sample that is gone by the next step;
- ``<row>+held``: each MPC row's own per-axis mean stiffness held constant on the same
  episodes: what the step-to-step chatter of that row costs;
- ``tuned`` / ``oracle``: the leaderboard's bounds, run here for a task variant
  (``--env-kwargs``), which has no records;
- ``pets-learnt`` / ``mpvic-learnt``: the agent with the reference profile's settings, learnt
  on the task (the variant, with ``--env-kwargs``) itself for ``--learn-budget`` env steps from
  the seed; the rows above use the models learnt on task a, as on the leaderboard;
- ``devilc-learnt`` / ``devilc-latent`` / ``devilc-goal`` (with ``--profile reference-ch10``,
  DEVILC's tasks): DEVILC as the profile trains it; the same with its GP rollouts drawn from the
  latent function's variance, without the observation noise (``include_noise=False``); and with
  the reference's move over each step as a GP input (``goal_input=True``).

Every episode goes to ``--out`` (JSON lines; a rerun resumes), and the table printed at the end
(cost over the tuned constant's [interval over seeds], headroom score, step-to-step stiffness
change |dK| in N/m) is made from that file alone.

    python benchmarks/ablation_cc.py [--rows analytic-fast penn-fast] [--seeds 0 1 2] [--episodes 3]
    python benchmarks/ablation_cc.py --table-only --doc docs/headroom.md   # the table of docs/headroom.md
    python benchmarks/ablation_cc.py --task Push --out docs/ablation_push.jsonl --doc docs/headroom.md
    python benchmarks/ablation_cc.py --env-kwargs '{"force_profile": "pulses"}' --rows tuned oracle penn-fast \
        --episodes 1 --out docs/ablation_cc_pulses.jsonl
    python benchmarks/ablation_cc.py --profile reference-ch10 --task Push --rows devilc-latent \
        --out docs/ablation_devilc_push.jsonl
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import gymnasium as gym
import numpy as np
import torch

import vilc_tasks  # noqa: F401  (registers the tasks)
from vilc_tasks.agents import make_agent
from vilc_tasks.agents.base import Agent
from vilc_tasks.agents.mpvic import PRESETS, MPVICAgent
from vilc_tasks.bench.episodes import run_episode
from vilc_tasks.bench.profiles import get_profile
from vilc_tasks.bench.records import RESULTS_FILE, latest_records, read_records
from vilc_tasks.bench.statistics import mean_ci

TASK = "vilc/CartesianCompliance-v0"
PROFILE = "reference-ch11"
#: the recorded agents each profile's table lists beside the rows run here
RECORDED_AGENTS: Dict[str, Tuple[str, ...]] = {"reference-ch11": ("mpvic", "pets", "stiff"),
                                               "reference-ch10": ("devilc", "stiff")}


def folder(profile: str) -> Path:
    """The reference leaderboard's folder of ``profile``."""
    return Path("leaderboard/reference") / profile
MPC_ROWS: Dict[str, Dict[str, Any]] = {
    "penn-fast": {"model": "penn", "preset": "fast"},
    "penn-thesis": {"model": "penn", "preset": "thesis"},
    "analytic-fast": {"model": "analytic", "preset": "fast"},
    "analytic-thesis": {"model": "analytic", "preset": "thesis"},
    "analytic-fast-avg0.7": {"model": "analytic", "preset": "fast", "force_smoothing": 0.7},
    "analytic-fast-avg0.9": {"model": "analytic", "preset": "fast", "force_smoothing": 0.9},
    "penn-fast-avg0.7": {"model": "penn", "preset": "fast", "force_smoothing": 0.7},
}


#: rows that run the leaderboard's own bounds here (on a task variant, which has no records)
BOUND_ROWS: Dict[str, Dict[str, Any]] = {"tuned": {}, "oracle": {"max_evals": 120}}
#: rows that learn on the task itself: row -> (agent, options over the reference profile's settings)
LEARNT_ROWS: Dict[str, Tuple[str, Dict[str, Any]]] = {
    "pets-learnt": ("pets", {}), "mpvic-learnt": ("mpvic", {}),
    "devilc-learnt": ("devilc", {}), "devilc-latent": ("devilc", {"include_noise": False}),
    "devilc-goal": ("devilc", {"goal_input": True})}
#: env steps a learnt row trains for, where neither --learn-budget nor the profile's budget says
LEARN_BUDGET = 5_000


def bound_agent(row: str, env: gym.Env, seed: int) -> Agent:
    agent = make_agent(row, **BOUND_ROWS[row])
    agent.train(env, 0, seed)
    return agent


def learnt_agent(row: str, env: gym.Env, seed: int, budget: Optional[int], profile: str) -> Agent:
    name, options = LEARNT_ROWS[row]
    spec = get_profile(profile)
    agent = make_agent(name, **{**spec.agent_kwargs.get(name, {}), **options})
    budget = budget if budget is not None else spec.agent_budgets.get(name, LEARN_BUDGET)
    started = time.perf_counter()
    agent.train(env, budget, seed)
    print(f"{row:>18s} seed {seed}: learnt on a budget of {budget} in {time.perf_counter() - started:.0f} s",
          flush=True)
    return agent


def mpc_agent(row: str, env: gym.Env, seed: int, learn_budget: Optional[int] = None,
              profile: str = PROFILE) -> Agent:
    if row in BOUND_ROWS:
        return bound_agent(row, env, seed)
    if row in LEARNT_ROWS:
        return learnt_agent(row, env, seed, learn_budget, profile)
    spec = MPC_ROWS[row]
    options = {**PRESETS[spec["preset"]], "refit_growth": 0.1, "force_smoothing": spec.get("force_smoothing", 0.0)}
    if spec["model"] == "analytic":
        agent = MPVICAgent(sample_noise=False, **options)
        agent.use_analytic_model(env, mass=1.0)
        return agent
    agent = MPVICAgent.from_model(str(folder(profile) / "models" / f"mpvic-seed{seed}.npz"), **options)
    agent.bind(env, seed)
    return agent


def held_agent(stiffness: Sequence[float], env: gym.Env) -> Agent:
    agent = make_agent("fixed", stiffness=[float(k) for k in stiffness])
    agent.train(env, 0, 0)
    return agent


def done_keys(path: Path) -> Dict[tuple, Dict[str, Any]]:
    if not path.exists():
        return {}
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return {(r["row"], r["seed"], r["reset_seed"]): r for r in rows}


def run_row(row: str, make: Callable[[gym.Env, int], Agent], env: gym.Env, seeds: Sequence[int],
            episodes: int, out: Path, profile_name: str = PROFILE) -> None:
    profile = get_profile(profile_name)
    done = done_keys(out)
    for seed in seeds:
        todo = [r for r in profile.eval_seeds(seed)[:episodes] if (row, seed, r) not in done]
        if not todo:
            continue
        agent = make(env, seed)
        for reset_seed in todo:
            started = time.perf_counter()
            episode, trace = run_episode(agent, env, reset_seed, max_steps=1000, record_trace=True)
            axes = ["xyz".index(d) for d in env.unwrapped.adapted_dofs]
            k = np.asarray(trace["stiffness"], dtype=float)[:, axes]
            entry = {"row": row, "seed": seed, "reset_seed": reset_seed, "return": episode["return"],
                     "mean_stiffness": k.mean(0).tolist(),
                     "step_change": float(np.abs(np.diff(k, axis=0)).mean()) if len(k) > 1 else 0.0,
                     "seconds": time.perf_counter() - started}
            with out.open("a") as f:
                f.write(json.dumps(entry) + "\n")
            print(f"{row:>18s} seed {seed} episode {reset_seed}: return {entry['return']:.2f}, "
                  f"|dK| {entry['step_change']:.0f} N/m ({entry['seconds']:.0f} s)", flush=True)


def recorded(agent: str, rows: Mapping[str, List[Mapping[str, Any]]], task: str,
             profile: str = PROFILE) -> Dict[int, Dict[int, float]]:
    """seed -> reset seed -> return of ``agent``: this file's row of that name if it has one
    (a task variant), else the recorded entries on the task."""
    out: Dict[int, Dict[int, float]] = {}
    if agent in rows:
        for e in rows[agent]:
            out.setdefault(int(e["seed"]), {})[int(e["reset_seed"])] = float(e["return"])
        return out
    for r in latest_records(read_records(folder(profile) / RESULTS_FILE)):
        if r["agent"] == agent and r["task"] == task and r["status"] == "ok":
            out[int(r["seed"])] = {int(e["reset_seed"]): float(e["return"]) for e in r["episodes"]}
    return out


def fmt(e: Any) -> str:
    """A mean with its interval, the mean alone, or nothing."""
    if e.has_interval:
        return f"{e.mean:.2f} [{e.lo:.2f}, {e.hi:.2f}]"
    return "" if not math.isfinite(e.mean) else f"{e.mean:.2f}"


def table(out: Path, seeds: Sequence[int], episodes: int, variant: bool = False, task: str = TASK,
          profile: str = PROFILE) -> List[str]:
    rows: Dict[str, List[Mapping[str, Any]]] = {}
    for entry in done_keys(out).values():
        rows.setdefault(entry["row"], []).append(entry)
    tuned, oracle = recorded("tuned", rows, task, profile), recorded("oracle", rows, task, profile)
    lines = ["| Variant | cost / tuned [95% CI] | headroom score | step-to-step dK (N/m) | episodes |",
             "|---|---|---|---|---|"]
    series: Dict[str, List[Mapping[str, Any]]] = {}
    if not variant:
        named = {f"{agent} (recorded)": recorded(agent, {}, task, profile) for agent in RECORDED_AGENTS[profile]}
        series = {name: [{"seed": s, "reset_seed": r, "return": ret} for s, eps in recs.items()
                         for r, ret in eps.items()] for name, recs in named.items()}
    series.update(rows)
    for name, entries in series.items():
        ratios, scores, n = [], [], 0
        for seed in seeds:
            mine = {e["reset_seed"]: e["return"] for e in entries if e["seed"] == seed}
            eps = [r for r in sorted(mine) if r in tuned.get(seed, {})][:episodes]
            if not eps:
                continue
            n += len(eps)
            c_agent = -np.mean([mine[r] for r in eps])
            c_tuned = -np.mean([tuned[seed][r] for r in eps])
            ratios.append(c_agent / c_tuned)
            if all(r in oracle.get(seed, {}) for r in eps):
                c_oracle = -np.mean([oracle[seed][r] for r in eps])
                if c_tuned > c_oracle:
                    scores.append((c_tuned - c_agent) / (c_tuned - c_oracle))
        ratio, score = mean_ci(ratios, floor=0.0), mean_ci(scores)
        change = [e["step_change"] for e in entries if "step_change" in e]
        lines.append(f"| {name} | {fmt(ratio)} | {fmt(score)} | {np.mean(change):.0f} | {n} |" if change
                     else f"| {name} | {fmt(ratio)} | {fmt(score)} | | {n} |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default=TASK, help="a ch. 11 task id or short name (default: %(default)s)")
    parser.add_argument("--rows", nargs="+", default=list(MPC_ROWS),
                        choices=list(BOUND_ROWS) + list(MPC_ROWS) + list(LEARNT_ROWS))
    parser.add_argument("--learn-budget", type=int,
                        help=f"training budget of the learnt rows (default: the profile's, else {LEARN_BUDGET} steps)")
    parser.add_argument("--profile", default=PROFILE, choices=list(RECORDED_AGENTS),
                        help="the reference experiment whose tasks, episodes and records are used")
    parser.add_argument("--env-kwargs", type=json.loads, default={}, metavar="JSON",
                        help='a task variant, e.g. \'{"force_profile": "pulses"}\' (then run the rows tuned and '
                             'oracle too: the records hold the default task only)')
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--out", type=Path, default=Path("docs/ablation_cc.jsonl"))
    parser.add_argument("--table-only", action="store_true")
    parser.add_argument("--doc", type=Path,
                        help="also write the table into this file's block named after the --out file's stem")
    args = parser.parse_args()
    torch.set_num_threads(1)
    profile = get_profile(args.profile)
    task = next((t for t in profile.tasks if args.task in (t, t.split("/")[1].rsplit("-", 1)[0])), None)
    if task is None:
        raise SystemExit(f"unknown task {args.task!r}; {args.profile}'s tasks are {list(profile.tasks)}")
    if not args.table_only:
        env = gym.make(task, **{**profile.env_kwargs.get(task, {}), **args.env_kwargs})
        for row in args.rows:
            run_row(row, lambda e, s, row=row: mpc_agent(row, e, s, args.learn_budget, args.profile), env,
                    args.seeds, args.episodes, args.out, args.profile)
            held: Dict[int, List[float]] = {}
            for entry in done_keys(args.out).values():
                if entry["row"] == row:
                    held.setdefault(entry["seed"], []).append(entry["mean_stiffness"])
            if row not in BOUND_ROWS:
                run_row(f"{row}+held", lambda e, s: held_agent(np.mean(held[s], axis=0), e), env,
                        [s for s in args.seeds if s in held], args.episodes, args.out, args.profile)
    lines = table(args.out, args.seeds, args.episodes, variant=bool(args.env_kwargs), task=task, profile=args.profile)
    print("\n".join(lines))
    if args.doc is not None:
        write_block(args.doc, args.out.stem, lines)


def write_block(doc: Path, name: str, lines: Sequence[str]) -> None:
    """Replace the text between the markers ``<!-- name:start -->`` and ``<!-- name:end -->`` of
    ``doc`` with ``lines`` (``name``: the episodes file's stem)."""
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    text = doc.read_text()
    if start not in text or end not in text:
        raise SystemExit(f"{doc} has no {start} ... {end} block")
    head, rest = text.split(start, 1)
    doc.write_text(head + start + "\n" + "\n".join(lines) + "\n" + end + rest.split(end, 1)[1])


if __name__ == "__main__":
    main()

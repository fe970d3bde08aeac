"""Leaderboard: profiles, driver (JSONL, resume), report (CSV, Markdown, PNG) and CLI, on the toy env."""
from __future__ import annotations

import csv
import dataclasses
import importlib.util
import json
import runpy
import sys
import time
import types
from importlib import metadata
from pathlib import Path
from typing import Any, Dict, List

import numpy as np
import pytest

from vilc_tasks.agents import registry
from vilc_tasks.agents.base import Agent
from vilc_tasks.bench import PROFILES, Profile, get_profile, read_records, run_benchmark, summarise, write_report
from vilc_tasks.bench.cli import main
from vilc_tasks.bench.profiles import Variant
from vilc_tasks.bench.records import RESULTS_FILE
from vilc_tasks.bench.tasks import resolve_task_id
from vilc_tasks.errors import UnknownNameError
from vilc_tasks.study.profiles import BASELINE_AGENTS, BASELINE_TASKS
from vilc_tasks.study.report import REPORT

# The toy env lives with the agent-protocol tests; load it by path so this works in any pytest import mode.
_spec = importlib.util.spec_from_file_location("_vilc_toy_env", Path(__file__).with_name("test_agents_protocol.py"))
_toy = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_toy)
TOY_ID = _toy.TOY_ID

AGENTS = ("compliant", "stiff", "force_scheduled", "adaptive")


def toy_profile(**changes: Any) -> Profile:
    fields = dict(name="toy", description="toy", tasks=(TOY_ID,), agents=AGENTS, seeds=(0, 1),
                  eval_episodes=2, train_budget=0, env_kwargs={TOY_ID: {"horizon": 20, "adapted_dofs": ("x", "z")}})
    fields.update(changes)
    return Profile(**fields)


def lines(path: Path) -> List[str]:
    return [line for line in path.read_text().splitlines() if line.strip()]


# -- profiles -----------------------------------------------------------------------
def test_quick_and_full_profiles() -> None:
    quick, full = get_profile("quick"), get_profile("full")
    assert quick.tasks == BASELINE_TASKS and len(quick.tasks) == 8
    assert quick.agents[:4] == BASELINE_AGENTS == ("compliant", "stiff", "force_scheduled", "adaptive")
    assert {"sac", "pilco"} <= set(quick.agents)
    thesis = get_profile("thesis-ch11")
    # learning agents get small budgets in "quick", the thesis's in "thesis"; baselines use none
    assert quick.budget("sac") < thesis.budget("sac") == 500_000
    assert len(quick.seeds) == 2 and 1 <= quick.eval_episodes <= 5
    assert len(full.seeds) > len(quick.seeds) and full.eval_episodes > quick.eval_episodes
    # Evaluation resets: same for every agent, distinct across seeds and episodes.
    assert set(quick.eval_seeds(0)).isdisjoint(quick.eval_seeds(1))
    assert len(set(full.eval_seeds(3))) == full.eval_episodes


def test_reference_and_thesis_groups_hold_the_three_experiments() -> None:
    from vilc_tasks.bench.profiles import GROUPS

    for group, budgets in (("reference", (20_000, 100_000)), ("thesis", (100_000, 500_000))):
        ch9, ch10, ch11 = (get_profile(name) for name in GROUPS[group])
        assert ch9.tasks == ("vilc/SweepForceTracking-v0", "vilc/SweepForceTracking-HFMC-v0")
        # PILCO twice: gains held per episode, and state feedback on an env taking gains every step
        assert ch9.agent_of("pilco-feedback") == "pilco" and ch9.options("pilco-feedback")["param_mode"] == "step"
        assert ch9.task_kwargs("pilco-feedback", ch9.tasks[0]) == {"approach_gap": 0.0, "param_mode": "step"}
        assert ch9.task_kwargs("pilco", ch9.tasks[1]) == {"approach_gap": 0.0}  # contact establishment
        assert ch9.options("pilco")["budget_unit"] == "episodes" and ch9.budget("pilco") == 15
        assert ch10.budget("devilc") == 12 and ch10.options("devilc") == {"budget_unit": "episodes"}
        assert set(ch10.tasks) == {"vilc/FallingObject-v0", "vilc/Push-v0", "vilc/WaterFilling-v0",
                                   "vilc/WaterPouring-v0"}
        assert ch11.env_kwargs["vilc/FallingObject-v0"] == {"variant": "sequence"}
        assert (ch11.budget("pets"), ch11.budget("sac")) == budgets
        assert ch11.common("sac-finetune") and not ch11.common("mpvic")
        # fine-tunings start from the transfer agent's file and skip its source task
        assert ch11.agent_of("sac-finetune") == "sac" and not ch11.runs("sac-finetune", ch11.transfer_source)
        assert ch11.source_kwargs("sac") == {} and ch11.source_kwargs("mpvic")["force_profile"] == "train"
        assert ch9.eval_episodes == ch10.eval_episodes == ch11.eval_episodes == 20
    from vilc_tasks.bench.plans import validate_profile

    for name in GROUPS["reference"] + GROUPS["thesis"]:
        validate_profile(get_profile(name))  # every agent takes its options
    ch11 = get_profile("reference-ch11")
    assert len(ch11.seeds) == 5 and len(get_profile("reference-ch9").seeds) == 5
    # SPEC: Push's cube mass is U(0.5, 1.0) kg in ch. 10 and U(0.5, 3.0) kg (the default) in ch. 11
    for group in ("reference", "thesis"):
        assert get_profile(f"{group}-ch10").task_kwargs("devilc", "vilc/Push-v0") == {"mass_range": (0.5, 1.0)}
        assert "mass_range" not in get_profile(f"{group}-ch11").task_kwargs("mpvic", "vilc/Push-v0")
    # the thesis gives MPVIC and PETS one budget: so does the reference; one fine-tuning grid
    assert ch11.budget("mpvic") == ch11.budget("pets") >= 20_000
    assert len({(f.eval_every, f.curve_episodes) for f in ch11.finetune.values()}) == 1
    assert all(f.curve_episodes >= 10 for f in ch11.finetune.values())


def test_profile_refuses_bad_variants_and_finetunings() -> None:
    from vilc_tasks.bench.profiles import FineTune, Variant

    with pytest.raises(ValueError, match="not a transfer agent"):
        toy_profile(finetune={"ft": FineTune("sac", 100, 10)})
    with pytest.raises(ValueError, match="eval_every"):
        toy_profile(transfer_source=TOY_ID, transfer_agents=("sac",), finetune={"ft": FineTune("sac", 100, 0)})
    with pytest.raises(ValueError, match="curve_episodes"):
        toy_profile(transfer_source=TOY_ID, transfer_agents=("sac",), finetune={"ft": FineTune("sac", 100, 10, 3)})
    with pytest.raises(ValueError, match="must be a Variant"):
        toy_profile(variants={"v": ("sac", {})})
    with pytest.raises(ValueError, match="not transfer agents"):
        toy_profile(source_env_kwargs={"sac": {}})
    with pytest.raises(UnknownNameError, match="sacc"):
        from vilc_tasks.bench.plans import validate_profile

        validate_profile(toy_profile(agents=("v",), variants={"v": Variant("sacc")}))


def test_unknown_profile_lists_the_valid_ones() -> None:
    with pytest.raises(KeyError) as err:
        get_profile("fast")
    assert isinstance(err.value, UnknownNameError)
    for name in PROFILES:
        assert name in str(err.value)


def test_profile_refuses_nonsense() -> None:
    with pytest.raises(ValueError, match="seeds has duplicates"):
        toy_profile(seeds=(0, 0))
    with pytest.raises(ValueError, match="agents is empty"):
        toy_profile(agents=())
    with pytest.raises(ValueError, match="eval_episodes"):
        toy_profile(eval_episodes=0)
    assert toy_profile().with_overrides(seeds=[3], eval_episodes=1).seeds == (3,)


def test_unknown_task_and_agent_are_refused_before_running(tmp_path) -> None:
    with pytest.raises(UnknownNameError, match=r"unknown task 'Nope'.*vilc_test/ToySpring-v0"):
        run_benchmark(toy_profile(tasks=("Nope",)), tmp_path, progress=False)
    with pytest.raises(UnknownNameError, match=r"unknown agent 'soft'.*compliant"):
        run_benchmark(toy_profile(agents=("soft",)), tmp_path, progress=False)
    with pytest.raises(ValueError, match="unknown option"):
        run_benchmark(toy_profile(agent_kwargs={"stiff": {"k": 1}}), tmp_path, progress=False)
    assert not (tmp_path / RESULTS_FILE).exists()
    assert resolve_task_id(TOY_ID) == TOY_ID


# -- driver + report ----------------------------------------------------------------
def test_end_to_end_run_writes_results_and_report(tmp_path) -> None:
    log: List[str] = []
    summary = run_benchmark(toy_profile(), tmp_path, progress=False, log=log.append)
    assert summary.ran == 6 and summary.resumed == 0 and not summary.failed
    assert any("adaptive" in m and "not applicable" in m for m in log)

    records = read_records(tmp_path / RESULTS_FILE)
    assert len(records) == 8 == len(lines(tmp_path / RESULTS_FILE))
    ok = [r for r in records if r["status"] == "ok"]
    assert {r["status"] for r in records} == {"ok", "not_applicable"} and len(ok) == 6
    for rec in ok:
        assert rec["samples"] == 0 and rec["wall_time_s"] > 0 and len(rec["episodes"]) == 2
        ep = rec["episodes"][0]
        assert ep["length"] == 20 and ep["return"] < 0
        assert ep["mean_cost"] == pytest.approx(-ep["return"] / ep["length"])
        assert {"max_deviation_m", "success"} <= set(ep["metrics"])
        # Only the first evaluation episode of the lowest seed records a per-step trace.
        assert (rec["trace"] is not None) == (rec["seed"] == 0)
        if rec["trace"]:
            assert len(rec["trace"]["stiffness"]) == 20 and len(rec["trace"]["f_ext"][0]) == 3

    # Same seeded resets for every agent, so they face the same pushes: the stiff
    # spring deflects less than the compliant one in every single episode.
    by = {(r["agent"], r["seed"]): r for r in ok}
    for seed in (0, 1):
        stiff, compliant = by[("stiff", seed)], by[("compliant", seed)]
        assert [e["reset_seed"] for e in stiff["episodes"]] == [e["reset_seed"] for e in compliant["episodes"]]
        for s, c in zip(stiff["episodes"], compliant["episodes"]):
            assert s["metrics"]["max_deviation_m"] < c["metrics"]["max_deviation_m"]

    report = write_report(tmp_path)
    rows = list(csv.DictReader(open(report.csv_path)))
    assert len(rows) == 6 * 2 + 2 and "metric:max_deviation_m" in rows[0]
    md = report.markdown_path.read_text()
    assert md == report.markdown
    assert f"## {TOY_ID}" in md and "| Agent | Return | Cost / ref" in md and "not applicable" in md
    png = report.plot_paths[TOY_ID]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"]({png.relative_to(tmp_path).as_posix()})" in md

    table = {s.agent: s for s in summarise(records)[TOY_ID]}
    # Scored against the better of the two fixed-stiffness baselines: it scores 1, the other more.
    ratios = {a: s.cost_ratio.mean for a, s in table.items() if s.status == "ok"}
    best = max(("compliant", "stiff"), key=lambda a: table[a].return_mean)
    assert {s.reference for s in table.values() if s.status == "ok"} == {best}
    assert ratios[best] == pytest.approx(1.0) and min(ratios.values()) <= 1.0 < max(ratios.values())
    assert table["adaptive"].status == "not_applicable"
    assert table["stiff"].metrics["max_deviation_m"][0] < table["compliant"].metrics["max_deviation_m"][0]


def test_resume_skips_done_entries_and_survives_a_torn_line(tmp_path) -> None:
    profile = toy_profile(agents=("compliant", "stiff"), eval_episodes=1)
    run_benchmark(profile, tmp_path, progress=False, log=lambda m: None)
    path = tmp_path / RESULTS_FILE
    first = lines(path)
    assert len(first) == 4

    again = run_benchmark(profile, tmp_path, progress=False, log=lambda m: None)
    assert again.ran == 0 and again.resumed == 4 and lines(path) == first

    # Drop one entry and leave a half-written line, as a killed run would.
    kept = [line for line in first if not (json.loads(line)["agent"] == "stiff" and json.loads(line)["seed"] == 1)]
    path.write_text("\n".join(kept) + '\n{"agent": "stiff", "ta')
    log: List[str] = []
    third = run_benchmark(profile, tmp_path, progress=False, log=log.append)
    assert third.ran == 1 and third.resumed == 3
    assert any("unreadable line" in m for m in log)
    records = read_records(path)
    assert sorted((r["agent"], r["seed"]) for r in records) == [
        ("compliant", 0), ("compliant", 1), ("stiff", 0), ("stiff", 1)]
    redone = next(r for r in records if (r["agent"], r["seed"]) == ("stiff", 1))
    original = next(r for r in map(json.loads, first) if (r["agent"], r["seed"]) == ("stiff", 1))
    assert redone["return_mean"] == original["return_mean"]  # seeded evaluation is reproducible

    fresh = run_benchmark(profile, tmp_path, fresh=True, progress=False, log=lambda m: None)
    assert fresh.ran == 4 and len(list(tmp_path.glob("results.*.jsonl"))) == 1


def test_a_record_is_added_whole_and_a_torn_line_is_closed(tmp_path) -> None:
    """The results file is written anew and renamed over the old one (a killed write() may stop
    short of a whole line; a rename cannot): readers see every line complete, a torn line an
    older writer left is closed, the scratch copy of a writer killed mid-copy is removed."""
    from vilc_tasks.bench.records import append_record, remove_partial_writes

    path = tmp_path / RESULTS_FILE
    path.write_text('{"agent": "a", "task": "t", "seed": 0, "status": "ok"}\n{"agent": "b", "ta')
    (tmp_path / f".{RESULTS_FILE}.123.tmp").write_text("a copy a killed writer left")
    remove_partial_writes(path)
    append_record(path, {"agent": "c", "task": "t", "seed": 1, "status": "ok"})
    assert [r["agent"] for r in read_records(path)] == ["a", "c"]
    assert path.read_text().endswith('"status": "ok"}\n') and len(lines(path)) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == [RESULTS_FILE]


def test_resume_runs_again_the_entries_a_changed_profile_makes_otherwise(tmp_path) -> None:
    """A record made with another budget, options, env or evaluation seeds no longer stands
    for its entry: a resume runs it again and the new record supersedes it; the rest stay."""
    from vilc_tasks.bench.records import entry_protocol, record_matches

    profile = toy_profile(agents=("compliant", "stiff"), eval_episodes=1)
    run_benchmark(profile, tmp_path, progress=False, log=lambda m: None)
    first = read_records(tmp_path / RESULTS_FILE)
    assert all(record_matches(r, entry_protocol(profile, r["agent"], r["task"], r["seed"])) for r in first)
    stiff = next(r for r in first if r["agent"] == "stiff")
    legacy = {k: v for k, v in stiff.items() if k != "protocol"}  # a record from before the field
    key = (legacy["agent"], legacy["task"], legacy["seed"])
    assert record_matches(legacy, entry_protocol(profile, *key))
    base = dict(agents=("compliant", "stiff"), eval_episodes=1)
    for changed in (dict(eval_episodes=2), dict(agent_kwargs={"stiff": {"stiffness": 1500.0}}),
                    dict(env_kwargs={TOY_ID: {"horizon": 25, "adapted_dofs": ("x", "z")}})):
        other = toy_profile(**{**base, **changed})
        assert not record_matches(legacy, entry_protocol(other, *key)), changed
        assert not record_matches(stiff, entry_protocol(other, *key)), changed
    log: List[str] = []
    stiffer = toy_profile(agents=("compliant", "stiff"), eval_episodes=1,
                          agent_kwargs={"stiff": {"stiffness": 1500.0}})
    again = run_benchmark(stiffer, tmp_path, progress=False, log=log.append)
    assert again.ran == 2 and again.resumed == 2  # the two stiff entries
    assert any("running them again" in m for m in log)
    latest = {(r["agent"], r["seed"]): r for r in read_records(tmp_path / RESULTS_FILE)}
    assert latest[("stiff", 0)]["agent_kwargs"] == {"stiffness": 1500.0}
    assert run_benchmark(stiffer, tmp_path, progress=False, log=lambda m: None).ran == 0


def test_redo_runs_again_the_entries_whose_record_names_no_code_or_all_of_them(tmp_path) -> None:
    """A record made before records carried their commit stands for its entry on a plain
    resume; ``redo="uncoded"`` runs it again, the new record naming its code supersedes it,
    and a record that names its code is left alone; ``redo="all"`` runs every entry again that
    this unmodified commit did not record."""
    from vilc_tasks.bench.records import code_version

    profile = toy_profile(agents=("compliant", "stiff"), seeds=(0,), eval_episodes=1)
    run_benchmark(profile, tmp_path, progress=False, log=lambda m: None)
    path = tmp_path / RESULTS_FILE
    records = read_records(path)
    old = next(r for r in records if r["agent"] == "stiff")
    path.write_text("".join(json.dumps({k: v for k, v in r.items() if not (r is old and k == "code")}) + "\n"
                            for r in records))
    assert run_benchmark(profile, tmp_path, progress=False, log=lambda m: None).ran == 0
    log: List[str] = []
    again = run_benchmark(profile, tmp_path, progress=False, log=log.append, redo="uncoded")
    assert again.ran == 1 and any("name no code" in m for m in log)
    stiff = [r for r in read_records(path) if r["agent"] == "stiff"]
    assert len(stiff) == 2 and "code" not in stiff[0] and stiff[1]["code"]["version"]
    assert stiff[1]["return_mean"] == old["return_mean"]
    assert run_benchmark(profile, tmp_path, progress=False, log=lambda m: None, redo="uncoded").ran == 0
    # "all" redoes what another commit recorded, and resumes: this commit's records stand
    older = {"version": "0", "commit": "0" * 40, "modified": False}
    path.write_text("".join(json.dumps({**r, "code": older}) + "\n" for r in read_records(path)))
    assert run_benchmark(profile, tmp_path, progress=False, log=lambda m: None, redo="all").ran == 2
    assert len(read_records(path)) == 5
    clean = code_version()["modified"] is False
    assert run_benchmark(profile, tmp_path, progress=False, log=lambda m: None, redo="all").ran == (0 if clean else 2)
    with pytest.raises(ValueError, match="unknown redo 'some'.*uncoded"):
        run_benchmark(profile, tmp_path, progress=False, log=lambda m: None, redo="some")


def test_failures_are_recorded_and_retried(tmp_path) -> None:
    broken = toy_profile(agents=("stiff",), seeds=(0,), env_kwargs={TOY_ID: {"adapted_dofs": ("q",)}})
    log: List[str] = []
    summary = run_benchmark(broken, tmp_path, progress=False, log=log.append)
    assert len(summary.failed) == 1 and any("could not make" in m for m in log)
    assert read_records(tmp_path / RESULTS_FILE)[0]["status"] == "error"
    assert "failed" in write_report(tmp_path, plots=False).markdown
    with pytest.raises(ValueError):
        run_benchmark(broken, tmp_path, progress=False, fail_fast=True, log=lambda m: None)

    fixed = run_benchmark(toy_profile(agents=("stiff",), seeds=(0,)), tmp_path, progress=False, log=lambda m: None)
    assert fixed.ran == 1
    table = summarise(read_records(tmp_path / RESULTS_FILE))[TOY_ID]
    assert [s.status for s in table] == ["ok"]


# -- CLI ----------------------------------------------------------------------------
def test_cli_runs_and_prints_the_leaderboard(tmp_path, capsys) -> None:
    out = tmp_path / "toy"
    argv = ["--tasks", TOY_ID, "--agents", "compliant,stiff", "force_scheduled", "--seeds", "0",
            "--episodes", "1", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert f"leaderboard: {out / 'leaderboard.md'}" in printed
    assert "| Agent | Return | Cost / ref" in printed and "force_scheduled" in printed
    assert (out / "results.csv").exists() and list((out / "plots").glob("*.png"))

    assert main(["--report-only", "--out", str(out), "--no-plots"]) == 0
    assert main(["--report-only", "--out", str(tmp_path / "empty")]) == 2
    assert "no results" in capsys.readouterr().err


@pytest.mark.parametrize("argv,names", [
    (["--profile", "fast"], ["quick", "full"]),
    (["--agents", "softest", "--tasks", TOY_ID], ["compliant", "force_scheduled", "adaptive"]),
    (["--tasks", "NoSuchTask"], [TOY_ID]),
    (["--seeds", "zero"], ["--seeds"]),
    (["--jobs", "0"], ["--jobs", ">= 1"]),
    (["--executor", "dask"], ["unknown executor 'dask'", "inprocess", "local", "ray"]),
    (["--executor", "ray", "--address", "127.0.0.1:1"], ["cannot reach a Ray cluster at 127.0.0.1:1"]),
    (["--executor", "ray", "--address", "nowhere"], ["--address must be host:port"]),
    (["--address", "127.0.0.1:1"], ["--address needs --executor ray"]),
])
def test_cli_usage_errors_name_the_valid_choices(tmp_path, capsys, argv, names) -> None:
    assert main(argv + ["--out", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vilc-bench: error:")
    for name in names:
        assert name in err


def test_python_dash_m_entry_point(monkeypatch, capsys) -> None:
    monkeypatch.setattr(sys, "argv", ["vilc-bench", "--list"])
    sys.modules.pop("vilc_tasks.bench.__main__", None)
    with pytest.raises(SystemExit) as exit_:
        runpy.run_module("vilc_tasks.bench", run_name="__main__")
    assert exit_.value.code == 0
    printed = capsys.readouterr().out
    assert "quick" in printed and "force_scheduled" in printed and TOY_ID in printed


# -- transfer: learn once on a source task, reuse everywhere -------------------------
class _MemoAgent(Agent):
    """Test agent: 'learns' the mean sensed force on the env it trains on, counts its trainings,
    and can be rebuilt from its file on another task (``from_model``, then ``bind``)."""

    name = "memo_test"
    transfers = True
    trainings = 0

    def bind(self, env, seed):
        self._bind(env)
        self._force = self._loaded
        return {"samples": 0}

    def train(self, env, budget, seed):
        binding = self._bind(env)
        type(self).trainings += 1
        obs, _ = env.reset(seed=seed)
        forces = []
        for _ in range(budget):
            obs, _, te, tu, _ = env.step(np.zeros(binding.action_dim, np.float32))
            forces.append(binding.obs_part(obs, "f_ext"))
            if te or tu:
                obs, _ = env.reset()
        self._force = np.mean(forces, axis=0)
        return {"samples": budget}

    def act(self, obs, info=None):
        return np.zeros(self.binding.action_dim, np.float32)

    def _arrays(self):
        return {"force": self._force}

    def _restore_arrays(self, arrays):
        self._force = np.asarray(arrays["force"])

    @classmethod
    def from_model(cls, path, **options):
        agent = cls(**options)
        agent._loaded = np.load(path)["force"]
        return agent


@pytest.fixture(scope="module", autouse=True)
def memo_agent_installed():
    """_MemoAgent installed the one way an agent is: an entry point of ``vilc_tasks.agents`` (of a
    package ``vilc_bench_test_agents`` made here)."""
    module = types.ModuleType("vilc_bench_test_agents")
    module.MemoAgent = _MemoAgent
    entry = metadata.EntryPoint("memo_test", "vilc_bench_test_agents:MemoAgent", registry.ENTRY_POINT_GROUP)
    real = metadata.entry_points

    def entry_points(**kwargs):  # other callers (e.g. fsspec, loaded with tensorboard) get the real answer
        eps = real(**kwargs)
        return list(eps) + [entry] if kwargs.get("group") == registry.ENTRY_POINT_GROUP else eps

    with pytest.MonkeyPatch.context() as patch:
        patch.setitem(sys.modules, "vilc_bench_test_agents", module)
        patch.setattr(registry.metadata, "entry_points", entry_points)
        registry.discover_agents(refresh=True)
        yield
        registry.AGENTS.pop("memo_test", None)


def test_transfer_agent_learns_once_per_seed_and_acts_on_every_task(tmp_path) -> None:
    other = dict(horizon=20, adapted_dofs=("z",))
    profile = toy_profile(
        tasks=(TOY_ID,), agents=("memo_test", "stiff"), seeds=(0, 1), eval_episodes=1, train_budget=0,
        agent_budgets={"memo_test": 15}, transfer_source=TOY_ID, transfer_agents=("memo_test",),
        transfer_env_kwargs={"horizon": 10, "adapted_dofs": ("x", "y", "z")}, env_kwargs={TOY_ID: other},
    )
    _MemoAgent.trainings = 0
    run_benchmark(profile, tmp_path, progress=False)
    run_benchmark(profile.with_overrides(agents=("memo_test",)), tmp_path / "again", progress=False)
    records = [r for r in read_records(tmp_path / RESULTS_FILE) if r["agent"] == "memo_test"]
    assert [r["status"] for r in records] == ["ok", "ok"]
    for r in records:
        assert r["trained_on"] == TOY_ID and r["samples"] == 0 and r["source_samples"] == 15
        assert r["adapted_dofs"] == ["z"]  # learnt on a 3-DoF source, bound to the 1-DoF task
    # one learnt file per seed, reused by the second benchmark folder only if it shares the files
    assert sorted(p.name for p in (tmp_path / "models").glob("*.npz")) == ["memo_test-seed0.npz", "memo_test-seed1.npz"]
    assert _MemoAgent.trainings == 4  # 2 seeds x 2 folders, never once per task
    report = write_report(tmp_path, plots=False, profile=dataclasses.replace(profile, report=REPORT))
    text = report.markdown
    assert "## Transfer" in text and "memo_test" in text.split("## Transfer")[1]


def test_a_transfer_model_learnt_with_another_budget_is_learnt_again(tmp_path) -> None:
    """The learnt file serves the profile only as long as it learns it alike: with a larger source
    budget a resume learns the models again and runs the transfer entries again on them."""
    from vilc_tasks.bench.plans import source_plan
    from vilc_tasks.bench.records import MODEL_DIR
    from vilc_tasks.bench.transfer import model_ready

    profile = toy_profile(
        tasks=(TOY_ID,), agents=("memo_test",), seeds=(0,), eval_episodes=1, train_budget=0,
        agent_budgets={"memo_test": 15}, transfer_source=TOY_ID, transfer_agents=("memo_test",),
        transfer_env_kwargs={"horizon": 10, "adapted_dofs": ("x", "y", "z")},
        env_kwargs={TOY_ID: dict(horizon=20, adapted_dofs=("z",))})
    _MemoAgent.trainings = 0
    run_benchmark(profile, tmp_path, progress=False)
    assert model_ready(source_plan(profile, "memo_test"), 0, tmp_path / MODEL_DIR)
    longer = dataclasses.replace(profile, agent_budgets={"memo_test": 30})
    assert not model_ready(source_plan(longer, "memo_test"), 0, tmp_path / MODEL_DIR)
    again = run_benchmark(longer, tmp_path, progress=False)
    assert again.ran == 1 and _MemoAgent.trainings == 2
    latest = read_records(tmp_path / RESULTS_FILE)[-1]
    assert latest["source_samples"] == 30 and model_ready(source_plan(longer, "memo_test"), 0, tmp_path / MODEL_DIR)
    assert run_benchmark(longer, tmp_path, progress=False).ran == 0 and _MemoAgent.trainings == 2


def test_transfer_agent_without_from_model_is_refused(tmp_path) -> None:
    with pytest.raises(ValueError, match="from_model"):
        run_benchmark(toy_profile(transfer_source=TOY_ID, transfer_agents=("stiff",)), tmp_path, progress=False)
    with pytest.raises(ValueError, match="transfer_source"):
        toy_profile(transfer_agents=("memo_test",))


def test_learning_curves_normalise_each_seed_and_plot(tmp_path) -> None:
    from vilc_tasks.bench.report import learning_curves, plot_learning_curves

    def rec(seed, costs):
        return {"agent": "devilc", "task": TOY_ID, "seed": seed, "status": "ok",
                "train_stats": {"episode_costs": costs}, "finished_at": "x"}

    records = [rec(0, [-40.0, -20.0, -10.0]), rec(1, [-8.0, -4.0, -2.0, -1.0])]
    curves = learning_curves(records)[TOY_ID]["devilc"]
    assert curves.shape == (2, 3)  # cut to the shortest run
    assert np.allclose(curves, [[1.0, 0.5, 0.25], [1.0, 0.5, 0.25]])
    paths = plot_learning_curves(records, tmp_path)
    assert paths[TOY_ID].exists() and paths[TOY_ID].stat().st_size > 1000


def test_agent_tasks_restrict_where_an_agent_runs(tmp_path) -> None:
    profile = toy_profile(agents=("stiff", "compliant"), seeds=(0,), eval_episodes=1,
                          agent_tasks={"compliant": ()})
    assert not profile.runs("compliant", TOY_ID) and profile.runs("stiff", TOY_ID)
    run_benchmark(profile, tmp_path, progress=False)
    assert {r["agent"] for r in read_records(tmp_path / RESULTS_FILE)} == {"stiff"}


def test_a_curve_reaches_the_target_where_it_stays_at_or_above_it() -> None:
    """Not at its first crossing: a curve that crosses by a little and falls back has not."""
    from vilc_tasks.bench.statistics import samples_to_reach

    curve = [(0.0, -40.0), (5.0, -9.99), (10.0, -30.7), (15.0, -9.0), (20.0, -8.0)]
    assert samples_to_reach(curve, -10.0) == 15.0
    assert samples_to_reach(curve[:3], -10.0) is None  # ends below: not reached
    assert samples_to_reach([(0.0, -5.0), (5.0, -6.0)], -10.0) == 0.0


def test_samples_to_match_reads_the_first_curve_point_reaching_the_reference() -> None:
    from vilc_tasks.bench.report import samples_to_match, training_curve

    sac = {"train_stats": {"eval": [{"samples": 100, "mean_return": -50.0}, {"samples": 200, "mean_return": -9.0}]}}
    pets = {"train_stats": {"episode_returns": [-40.0, -12.0, -8.0], "episode_end_samples": [50, 100, 150]}}
    assert training_curve(sac) == ((100.0, -50.0), (200.0, -9.0))
    assert samples_to_match([training_curve(sac), training_curve(pets)], reference=-10.0) == 175.0
    assert samples_to_match([training_curve(pets)], reference=-1.0) is None
    assert training_curve({"train_stats": {}}) == ()


def test_backend_entries_are_kept_apart_and_unknown_backends_refused() -> None:
    from vilc_tasks.bench.tasks import entry_task, split_entry_task

    assert entry_task("vilc/Push-v0", "robosuite") == "vilc/Push-v0"
    assert split_entry_task(entry_task("vilc/Push-v0", "maniskill")) == ("vilc/Push-v0", "maniskill")
    assert get_profile("parity").backends == ("robosuite", "maniskill")
    with pytest.raises(ValueError, match="valid backends"):
        toy_profile(backends=("robosuite", "bullet"))


def test_parity_table_puts_the_backends_side_by_side() -> None:
    from vilc_tasks.bench.report import leaderboard_markdown

    def rec(task: str, backend: str, ret: float, dev: float) -> dict:
        return {"status": "ok", "agent": "stiff", "task": task, "backend": backend, "seed": 0,
                "return_mean": ret, "mean_cost_mean": -ret / 10, "metrics": {"mean_deviation_m": dev},
                "samples": 0, "wall_time_s": 1.0, "episodes": []}

    md = leaderboard_markdown([rec("vilc/Push-v0", "robosuite", -10.0, 0.02),
                               rec("vilc/Push-v0@maniskill", "maniskill", -11.0, 0.03)])
    assert "## Backend parity" in md
    row = next(line for line in md.splitlines() if "| Push | stiff | mean_deviation_m |" in line)
    assert "| 0.02" in row and "| 0.03" in row and "1.50" in row
    assert "Push (maniskill)" in md


def test_checkpointing_profile_resumes_an_interrupted_entry_and_cleans_up(tmp_path, monkeypatch) -> None:
    """With ``checkpoints``, PETS trains with a checkpoint under <out>/checkpoints/: a run killed
    mid-training resumes from it, and the file is gone once the entry is recorded."""
    import gymnasium as gym

    from vilc_tasks.agents.pets import PETSAgent

    toy = "vilc_test/ImpedanceToy-v0"
    if toy not in gym.registry:
        gym.register(toy, entry_point="vilc_tasks.toys.impedance:ImpedanceToy",
                     kwargs={"dofs": ("z",), "force_profile": "step", "horizon": 20})
    small = {"hidden": (16,), "population": 20, "elites": 4, "iterations": 2, "particles": 5, "max_epochs": 2}
    profile = toy_profile(tasks=(toy,), env_kwargs={}, agents=("pets",), seeds=(0,), eval_episodes=1,
                          train_budget=50, checkpoints=True, agent_kwargs={"pets": small})
    real_fit, fits = PETSAgent._fit, [0]

    def crash_on_second_fit(self, data, seed):
        fits[0] += 1
        if fits[0] == 2:
            raise KeyboardInterrupt
        return real_fit(self, data, seed)

    monkeypatch.setattr(PETSAgent, "_fit", crash_on_second_fit)
    with pytest.raises(KeyboardInterrupt):
        run_benchmark(profile, tmp_path, progress=False, log=lambda m: None)
    ckpts = list((tmp_path / "checkpoints").iterdir())
    assert len(ckpts) == 1 and ckpts[0].name.startswith("pets-")
    monkeypatch.setattr(PETSAgent, "_fit", real_fit)
    summary = run_benchmark(profile, tmp_path, progress=False, log=lambda m: None)
    assert summary.ran == 1 and not summary.failed
    assert not list((tmp_path / "checkpoints").iterdir())
    (record,) = [r for r in read_records(tmp_path / RESULTS_FILE) if r["status"] == "ok"]
    assert record["samples"] == 50 and "checkpoint" not in record["agent_kwargs"]


def test_executor_settings_are_checked_before_anything_runs(tmp_path) -> None:
    from vilc_tasks.bench.executors import ExecutorError, make_executor

    with pytest.raises(ExecutorError, match="--jobs must be a whole number >= 1"):
        make_executor(jobs=0)
    with pytest.raises(ExecutorError, match="valid executors are: inprocess, local, ray"):
        make_executor("threads")
    with pytest.raises(ExecutorError, match="--jobs 3 needs --executor local or ray"):
        make_executor("inprocess", jobs=3)
    with pytest.raises(ExecutorError, match="--address is for --executor ray"):
        make_executor("local", jobs=2, address="127.0.0.1:6379")
    with pytest.raises(ExecutorError, match="cannot reach a Ray cluster"):
        run_benchmark(toy_profile(), tmp_path, executor="ray", address="127.0.0.1:1", progress=False)
    assert not (tmp_path / RESULTS_FILE).exists()


def test_storage_probe_names_what_a_worker_cannot_see_or_write(tmp_path) -> None:
    from vilc_tasks.bench.executors import probe_storage

    assert "does not see the driver's output folder" in probe_storage(str(tmp_path / "elsewhere"), ".t", "x")
    (tmp_path / ".t").write_text("other")
    assert "sees another" in probe_storage(str(tmp_path), ".t", "x")
    (tmp_path / ".t").write_text("x")
    assert probe_storage(str(tmp_path), ".t", "x") is None
    assert (tmp_path / "models").is_dir() and (tmp_path / "checkpoints").is_dir()


def test_estimate_on_the_cli(capsys) -> None:
    argv = ["--tasks", TOY_ID, "--agents", "stiff", "compliant", "--seeds", "0", "1", "--estimate",
            "--jobs", "4", "--no-progress"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "profile quick: 4 entries (4 applicable, 0 not)" in printed
    assert "| stiff |" in printed and "wall time at 4 worker(s)" in printed


def test_estimate_of_a_run_under_way_prices_pending_entries_from_their_recorded_siblings(tmp_path) -> None:
    """Recorded entries count at their measured wall time; a pending seed of a recorded (agent,
    task) at its siblings' mean; an agent with no record at the calibration."""
    from vilc_tasks.bench.estimate import estimate, format_progress, progress

    run_benchmark(toy_profile(agents=("stiff",), seeds=(0, 1)), tmp_path, progress=False, log=lambda m: None)
    records = read_records(tmp_path / RESULTS_FILE)
    for r in records:  # as if each had taken an hour, so the calibration cannot match by chance
        r["wall_time_s"] = 3600.0 * (1 + r["seed"])
    est = estimate(toy_profile(agents=("stiff", "compliant"), seeds=(0, 1, 2)), progress=False, log=lambda m: None)
    prog = progress(est, records, tmp_path / "models")
    assert prog.done_s == {("stiff", TOY_ID, 0): 3600.0, ("stiff", TOY_ID, 1): 7200.0}
    assert prog.from_records == (("stiff", TOY_ID, 2),)
    assert prog.left.entry_s[("stiff", TOY_ID, 2)] == 5400.0
    assert prog.left.entry_s[("compliant", TOY_ID, 1)] == est.entry_s[("compliant", TOY_ID, 1)] < 60
    assert prog.scaled == ()
    assert set(prog.left.entry_s) == set(est.entry_s) - set(prog.done_s)
    printed = format_progress(prog, 2)
    assert "recorded: 2 of 6 applicable entries, 3 process-hours measured" in printed
    assert "left: 4 entries" in printed and "(1 at their recorded siblings'" in printed
    assert "wall time left at 2 worker(s): 90 min" in printed
    assert prog.load is not None and prog.load < 1 and "warning" not in printed
    # stiff recorded on the toy only: on a second task its calibration is scaled by the toy's
    # measured / calibrated time
    other = "vilc/ImpedanceToy-Slow-v0"
    est.entry_s[("stiff", other, 0)] = 2.0
    prog = progress(est, records, tmp_path / "models")
    ratio = 10800.0 / (est.entry_s[("stiff", TOY_ID, 0)] + est.entry_s[("stiff", TOY_ID, 1)])
    assert prog.scaled == (("stiff", other, 0),)
    assert prog.left.entry_s[("stiff", other, 0)] == pytest.approx(2.0 * ratio)
    # a calibration 10x slower than the recorded fixed-gain entries: the machine was loaded then
    for r in records:
        r["wall_time_s"] = est.entry_s[("stiff", TOY_ID, r["seed"])] / 10
    prog = progress(est, records, tmp_path / "models")
    assert prog.load == pytest.approx(10.0)
    printed = format_progress(prog, 2)
    assert "warning: the calibration ran 10.0x slower" in printed
    # the calibrated entries at a tenth; those priced off the run's own times (siblings, scaled) as they are
    left = prog.left.entry_s
    expected = left[("stiff", TOY_ID, 2)] + left[("stiff", other, 0)] + sum(
        left[("compliant", TOY_ID, seed)] for seed in (0, 1, 2)) / 10
    assert f"at the run's speed: about {expected / 3600:.3g} process-hours left" in printed
    # a variant's label (as ch. 9's pilco-feedback) counts as the agent it runs
    est.profile = dataclasses.replace(est.profile, agents=est.profile.agents + ("stiff-v",),
                                      variants={"stiff-v": Variant("stiff")})
    est.entry_s.update({("stiff-v", TOY_ID, s): est.entry_s[("stiff", TOY_ID, s)] for s in (0, 1, 2)})
    renamed = [{**r, "agent": "stiff-v"} for r in records]
    assert progress(est, renamed, tmp_path / "models").load == pytest.approx(10.0)


def test_records_say_where_they_ran_and_the_bar_counts_entries(tmp_path) -> None:
    log: List[str] = []
    summary = run_benchmark(toy_profile(agents=("stiff", "adaptive")), tmp_path, progress=False, log=log.append)
    assert summary.executor == "inprocess" and summary.ran == 2
    for rec in read_records(tmp_path / RESULTS_FILE):
        assert rec["executor"] == "inprocess" and rec["host"] and rec["cpus"] == 1
        assert rec["machine"]["torch_cpu"] and rec["machine"]["cpu"]  # the kernels its floats came from
    done = [m for m in log if m.startswith("done")]
    assert len(done) == 2 and all("stiff | " + TOY_ID in m and "return" in m and m.endswith(" s") for m in done)


def test_rerun_reproduces_a_recorded_entry_and_names_missing_ones(tmp_path) -> None:
    from vilc_tasks.bench.driver import rerun_entry

    profile = toy_profile(agents=("stiff", "force_scheduled"), seeds=(0, 1))
    run_benchmark(profile, tmp_path, progress=False, log=lambda m: None)
    result = rerun_entry(profile, tmp_path, "force_scheduled", TOY_ID, 1)
    assert result["recorded"]["return_mean"] == result["rerun"]["return_mean"]
    assert result["difference"]["return_mean"] == 0.0 and result["difference"]["episode_return_max"] == 0.0
    assert set(result["difference"]["metrics"]) == set(result["recorded"]["metrics"])
    with pytest.raises(UnknownNameError, match="force_scheduled .* 1") as err:
        rerun_entry(profile, tmp_path, "stiff", TOY_ID, 7)
    assert "no finished record of stiff" in str(err.value)


def test_rerun_each_reruns_one_entry_per_agent_and_the_leaderboard_lists_it(tmp_path) -> None:
    from vilc_tasks.bench.records import RERUNS_FILE
    from vilc_tasks.bench.reruns import rerun_each

    profile = toy_profile(agents=("stiff", "force_scheduled"), seeds=(0, 1))
    run_benchmark(profile, tmp_path, progress=False, log=lambda m: None)
    planned = dataclasses.replace(profile, agents=("stiff", "force_scheduled", "compliant"))
    done = rerun_each(planned, tmp_path)
    ran = {r["agent"]: r for r in done if r["status"] == "ok"}
    assert set(ran) == {"stiff", "force_scheduled"}
    for rec in ran.values():  # the same code reproduces its record exactly
        assert rec["rerun"]["return_mean"] == rec["recorded"]["return_mean"]
        assert rec["difference"]["episode_return_max"] == 0.0
        assert rec["command"].endswith(f"--rerun {rec['agent']} {TOY_ID} {rec['seed']}")
    assert [r["reason"] for r in done if r["agent"] == "compliant"] == ["no finished record yet"]
    n = len(read_records(tmp_path / RERUNS_FILE))
    if all(r["rerun"]["modified"] is False for r in ran.values()):  # a clean checkout: done entries are skipped
        assert rerun_each(planned, tmp_path) == [] and len(read_records(tmp_path / RERUNS_FILE)) == n
    assert all(rec["recorded"]["machine"] == rec["rerun"]["machine"] for rec in ran.values())
    text = write_report(tmp_path, profile=planned, plots=False).markdown
    assert "| kernels |" in text and "| same |" in text
    assert "## Reruns" in text and "- compliant: not rerun, no finished record yet." in text
    assert f"--rerun stiff {TOY_ID}" in text
    assert "superseded" not in text
    # once the rerun entry runs again, its rerun row says that the record it checked is superseded
    stiff = next(r for r in done if r["agent"] == "stiff")
    results = tmp_path / RESULTS_FILE
    older = {"version": "0", "commit": "0" * 40, "modified": False}  # as another commit recorded them
    results.write_text("".join(json.dumps({**r, "code": older}) + "\n" for r in read_records(results)))
    time.sleep(1.1)  # records are stamped to the second
    run_benchmark(dataclasses.replace(profile, agents=("stiff",), seeds=(stiff["seed"],)), tmp_path,
                  progress=False, log=lambda m: None, redo="all")
    text = write_report(tmp_path, profile=planned, plots=False).markdown
    row = next(line for line in text.splitlines() if line.startswith("| stiff |") and "--rerun stiff" in line)
    assert "superseded by the record of" in row
    # an agent whose every entry took longer than the limit is left out, and said so
    assert "more than 0 min" in rerun_each(profile, tmp_path, max_minutes=0.0)[0]["reason"]


def test_readme_block_is_generated_from_the_results_and_nothing_else(tmp_path) -> None:
    from vilc_tasks.bench.headline import HEADLINE_HEADER
    from vilc_tasks.bench.report import README_END, README_START, update_readme

    profile = toy_profile(name="toy-a", agents=("stiff", "compliant"), seeds=(0,))
    run_benchmark(profile, tmp_path / "group" / "toy-a", progress=False, log=lambda m: None)
    readme = tmp_path / "README.md"
    readme.write_text(f"# Project\n\nintro\n\n{README_START}\nstale numbers\n{README_END}\n\n## After\n")
    # as planned now, toy-a also has a learner that has not run yet
    planned = dataclasses.replace(profile, agents=("stiff", "compliant", "pilco"))
    update_readme(readme, tmp_path / "group", [planned, toy_profile(name="toy-b")], link="group/README.md")
    text = readme.read_text()
    assert text.startswith("# Project\n\nintro\n\n") and text.endswith("\n\n## After\n")
    block = text.split(README_START)[1].split(README_END)[0]
    assert "stale numbers" not in text and "Entries recorded: toy-a 2 of 3, toy-b 0 of 8." in block
    assert "| " + " | ".join(HEADLINE_HEADER) + " |" in block
    # the toy has no tuned constant and no oracle: no headroom, the best fixed baseline is the
    # reference, the baselines are no learners, and the planned learner is pending
    assert "| toy-a | ToySpring | none (reference: stiff) | cost / stiff: pilco pending |" in block
    assert "[the full leaderboard](group/README.md)" in block
    assert "\n#" not in block and "| stiff |" not in block  # no headings, no overall table: the headline only
    assert len(block.strip().splitlines()) <= 10
    (tmp_path / "plain.md").write_text("no markers")
    with pytest.raises(ValueError, match="results:start"):
        update_readme(tmp_path / "plain.md", tmp_path / "group", [profile], link="x")


def _headroom_record(agent: str, task: str, seed: int, costs: List[float], samples: int = 0) -> Dict[str, Any]:
    episodes = [{"reset_seed": 1_000_000 + 1000 * seed + i, "return": -c, "length": 40} for i, c in enumerate(costs)]
    return {"status": "ok", "agent": agent, "task": task, "seed": seed, "return_mean": -float(np.mean(costs)),
            "mean_cost_mean": float(np.mean(costs)) / 40, "metrics": {}, "samples": samples, "wall_time_s": 1.0,
            "episodes": episodes, "train_stats": {}}


def test_readme_headline_gives_each_task_its_headroom_and_the_learners_scores(tmp_path) -> None:
    from vilc_tasks.bench.report import README_END, README_START, update_readme

    push, drawer = "vilc/Push-v0", "vilc/DrawerOpening-v0"
    records = []
    for seed in (0, 1):  # the oracle ran the first 2 of 4 episodes per seed
        records.append(_headroom_record("tuned", push, seed, [10.0, 12.0, 30.0, 30.0], samples=100))
        records.append(_headroom_record("oracle", push, seed, [6.0, 8.0], samples=100))
        records.append(_headroom_record("stiff", push, seed, [13.0, 15.0, 31.0, 31.0]))
        records.append(_headroom_record("mpvic", push, seed, [8.0, 10.0 + seed * 2, 5.0, 5.0], samples=500))
        records.append(_headroom_record("tuned", drawer, seed, [20.0, 20.0], samples=100))  # no oracle yet
        records.append(_headroom_record("mpvic", drawer, seed, [30.0 + 10 * seed, 30.0 + 10 * seed], samples=500))
    folder = tmp_path / "group" / "custom"
    folder.mkdir(parents=True)
    (folder / RESULTS_FILE).write_text("".join(json.dumps(r) + "\n" for r in records))
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "headroom.md").write_text("# Headroom\n")
    readme = tmp_path / "README.md"
    readme.write_text(f"# r\n{README_START}\n{README_END}\n")
    update_readme(readme, tmp_path / "group", ["custom"], link="group/README.md")
    block = readme.read_text().split(README_START)[1].split(README_END)[0]
    # headroom 1 - 7 / 11 on both seeds; mpvic's score (11 - 9) / 4 = 0.5 and (11 - 10) / 4 = 0.25,
    # as the leaderboard's headroom table has them (tests/unit/test_tuned_oracle.py); stiff is no learner.
    # Two seeds: the t-interval is mean +- t(0.975, 1) |a - b| / 2 = 0.375 +- 12.706 x 0.125
    assert "| custom | Push | 0.36 [0.36, 0.36], 2 seeds | mpvic 0.38 [-1.21, 1.96] |" in block
    # mpvic's cost over tuned's: 30 / 20 and 40 / 20, so 1.75 +- 12.706 x 0.25, cut at 0
    assert "| custom | DrawerOpening | no oracle yet | cost / tuned: mpvic 1.75 [0.00, 4.93] |" in block
    assert "[headroom](docs/headroom.md)" in block and "docs/leaderboard.md" not in block  # the pages that exist
    assert len(block.strip().splitlines()) <= 10


def test_the_project_readme_is_a_landing_page_with_the_generated_headline() -> None:
    from vilc_tasks.bench.headline import HEADLINE_HEADER
    from vilc_tasks.bench.report import README_END, README_START

    text = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 250  # the rest lives in docs/
    block = text.split(README_START)[1].split(README_END)[0]
    assert "| " + " | ".join(HEADLINE_HEADER) + " |" in block and "\n#" not in block
    assert len(block.strip().splitlines()) <= 40


def test_cli_group_report_lists_pending_experiments_and_fills_the_readme(tmp_path, capsys) -> None:
    from vilc_tasks.bench.profiles import GROUPS

    readme = tmp_path / "README.md"
    readme.write_text("# r\n<!-- results:start -->\n<!-- results:end -->\n")
    top = tmp_path / "reference"
    assert main(["--profile", "reference", "--report-only", "--out", str(top), "--no-plots",
                 "--readme", str(readme)]) == 0
    page = (top / "README.md").read_text()
    for name in GROUPS["reference"]:
        assert f"## {name}" in page and f"Pending: no results yet in `{name}/results.jsonl`" in page
    block = readme.read_text()
    assert "Entries recorded: reference-ch9 0 of 30, reference-ch10 0 of 120, reference-ch11 0 of 190." in block
    assert "`vilc-bench --profile reference --report-only --readme README.md`" in block
    assert len(block.splitlines()) <= 10  # no results: no table
    assert main(["--profile", "quick", "--readme", str(readme), "--report-only"]) == 2
    assert "--readme needs a group profile" in capsys.readouterr().err
    assert main(["--profile", "reference", "--out", str(top), "--rerun", "stiff", "Push", "0"]) == 2
    assert "no finished record of stiff vilc/Push-v0 seed 0" in capsys.readouterr().err


def test_fine_tuning_resumes_after_a_kill_between_chunks(tmp_path, monkeypatch) -> None:
    """Killed after its first chunk, a fine-tuning entry resumes from the chunk's file and
    ends with the curve and agent of an uninterrupted run."""
    from vilc_tasks.agents.pets import PETSAgent
    from vilc_tasks.bench import transfer
    from vilc_tasks.bench.plans import entry_plan
    from vilc_tasks.bench.profiles import FineTune
    from vilc_tasks.toys.impedance import ImpedanceToy

    small = {"hidden": (8,), "population": 10, "elites": 2, "iterations": 1, "particles": 5, "max_epochs": 1}
    profile = toy_profile(agents=("pets-ft",), seeds=(0,), eval_episodes=1, transfer_source=TOY_ID,
                          transfer_agents=("pets",), agent_kwargs={"pets": small},
                          finetune={"pets-ft": FineTune("pets", 40, 20, curve_episodes=1)})
    env = ImpedanceToy(dofs=("z",), force_profile="constant", force=(0.0, 0.0, 8.0), horizon=10)
    source = PETSAgent(**small)
    source.train(env, 20, 0)
    source.save(tmp_path / "source.npz")

    def start():
        return PETSAgent.from_model(str(tmp_path / "source.npz"), **small)

    plan = entry_plan(profile, "pets-ft", TOY_ID, 0)
    _, whole = transfer.fine_tune(start(), env, plan, tmp_path / "whole")
    real, calls = transfer.run_episode, []

    def dies_on_the_third_evaluation(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt("killed")
        return real(*args, **kwargs)

    monkeypatch.setattr(transfer, "run_episode", dies_on_the_third_evaluation)
    with pytest.raises(KeyboardInterrupt):
        transfer.fine_tune(start(), env, plan, tmp_path / "resumed")
    assert json.loads((tmp_path / "resumed" / "state.json").read_text())["samples"] == 20
    monkeypatch.setattr(transfer, "run_episode", real)
    _, resumed = transfer.fine_tune(start(), env, plan, tmp_path / "resumed")
    assert resumed["curve"] == whole["curve"] and [p["samples"] for p in whole["curve"]] == [0, 20, 40]
    assert not (tmp_path / "resumed").exists() and not (tmp_path / "whole").exists()


def test_pending_entries_match_records_when_the_profile_names_tasks_short() -> None:
    from vilc_tasks.bench.report import pending_entries

    profile = Profile(name="p", description="short names", tasks=("Push",), agents=("stiff",), seeds=(0, 1),
                      eval_episodes=1, train_budget=0)
    records = [{"agent": "stiff", "task": "vilc/Push-v0", "seed": 0, "status": "ok"}]
    assert pending_entries(profile, records) == [("stiff", "vilc/Push-v0", 1)]


def test_estimate_counts_the_model_fits_of_the_refit_schedule() -> None:
    """A planner's fits cost seconds per fitted transition times the transitions of every fit:
    at growth 0 a 20 000-step run of 100-step episodes fits about 100x its data, at 0.1 about 10x;
    a fine-tuning's later chunks refit on the chunks before as well."""
    from vilc_tasks.bench.calibration import AgentCost, fit_seconds

    def cost(growth: float) -> AgentCost:
        return AgentCost("task", 100, 0.0, 0.0, 0.0, fit_s_per_transition=1e-3, refit_growth=growth)

    every, scheduled = fit_seconds(cost(0.0), 20_000, 100), fit_seconds(cost(0.1), 20_000, 100)
    assert every == pytest.approx(1e-3 * (sum(range(100, 20_000, 100)) + 20_000))
    assert 10 < scheduled / 20 < 12.5 and every / scheduled > 8
    assert fit_seconds(cost(0.1), 0, 100) == 0.0
    assert fit_seconds(AgentCost("task", 100, 0.0, 0.0, 0.0), 20_000, 100) == 0.0  # not a planner
    chunked = fit_seconds(cost(0.1), 20_000, 100, chunk=5_000)
    assert chunked > fit_seconds(cost(0.1), 5_000, 100) * 4  # later chunks start from 5k, 10k, 15k


def test_estimate_counts_the_search_of_tuned_and_the_replays_of_the_oracle_on_its_episodes(tmp_path) -> None:
    from vilc_tasks.agents.tuned import TunedConfig, search_episodes
    from vilc_tasks.bench.estimate import estimate

    profile = toy_profile(agents=("stiff", "tuned", "oracle"), seeds=(0,), eval_episodes=4,
                          agent_kwargs={"oracle": {"max_evals": 10}}, agent_eval_episodes={"oracle": 2})
    assert profile.eval_seeds(0, "oracle") == profile.eval_seeds(0)[:2]
    est = estimate(profile, progress=False, log=lambda m: None)
    task = est.tasks[TOY_ID]
    assert task.action_dim == 2
    episode = task.episode_steps * task.step_s + task.reset_s
    searched = search_episodes(TunedConfig(), 2)
    assert searched == (7 + 6 + 2 * 3) * 2
    stiff, tuned, oracle = (est.entry_s[(a, TOY_ID, 0)] for a in ("stiff", "tuned", "oracle"))
    assert tuned - stiff == pytest.approx(searched * episode, rel=1e-9)
    # the oracle: the same search, 2 evaluation episodes instead of 4, each with 10 replays
    assert oracle - stiff == pytest.approx((searched + 10 * 2 - 2) * episode, rel=1e-6, abs=1e-9)
    # the run spends no more than that: the search's samples, the oracle on its 2 episodes only
    run_benchmark(profile, tmp_path, progress=False, log=lambda m: None)
    records = {r["agent"]: r for r in read_records(tmp_path / RESULTS_FILE)}
    assert records["tuned"]["samples"] <= searched * task.episode_steps
    assert [e["reset_seed"] for e in records["oracle"]["episodes"]] == list(profile.eval_seeds(0)[:2])
    assert all(e["plan"]["evaluations"] <= 10 for e in records["oracle"]["episodes"])
    assert {s.reference for s in summarise(read_records(tmp_path / RESULTS_FILE))[TOY_ID]} == {"tuned"}


def test_code_version_names_the_commit_and_ignores_the_results_folders(tmp_path):
    """A record's ``modified`` says whether code differed from the commit; the results files a
    run appends to (leaderboard/, results/) do not count."""
    import subprocess

    from vilc_tasks.bench.records import _code_version

    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    git("init", "-q")
    git("config", "user.email", "a@b.c")
    git("config", "user.name", "a")
    for rel in ("pkg/code.py", "leaderboard/ref/results.jsonl", "results/quick/results.jsonl"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("x\n")
    git("add", ".")
    git("commit", "-q", "-m", "start")
    clean = _code_version(tmp_path, "0.1.0")
    assert len(clean["commit"]) == 40 and clean["modified"] is False
    for rel in ("leaderboard/ref/results.jsonl", "results/quick/results.jsonl"):
        (tmp_path / rel).write_text("x\ny\n")
    assert _code_version(tmp_path, "0.1.0")["modified"] is False
    (tmp_path / "pkg/code.py").write_text("changed\n")
    assert _code_version(tmp_path, "0.1.0")["modified"] is True
    assert _code_version(tmp_path / "nowhere", "0.1.0") == {"version": "0.1.0", "commit": None, "modified": None}


def test_same_kernels_compares_torch_and_blas_and_says_when_it_cannot_tell() -> None:
    from vilc_tasks.bench.records import machine, same_kernels

    here = machine()
    assert same_kernels(here, dict(here)) is True
    assert same_kernels(here, {**here, "cpu": "another model"}) is True  # the kernels decide, not the name
    assert same_kernels(here, {**here, "torch_cpu": "AVX512" if here["torch_cpu"] != "AVX512" else "AVX2"}) is False
    assert same_kernels(None, here) is None and same_kernels(here, {}) is None


def test_stiffness_force_correlation_pools_the_adapted_axes_and_is_undefined_for_a_constant() -> None:
    from vilc_tasks.bench.episodes import stiffness_force_correlation

    t = np.linspace(0.0, 1.0, 50)
    force = np.zeros((50, 3))
    force[:, 2] = -5.0 * t  # a weight growing downwards: its magnitude is what the stiffness follows
    stiffness = np.full((50, 3), 500.0)
    stiffness[:, 2] = 200.0 + 400.0 * t
    assert stiffness_force_correlation(stiffness, force, ("z",)) == pytest.approx(1.0)
    assert stiffness_force_correlation(stiffness[::-1], force, ("z",)) == pytest.approx(-1.0)
    noisy = stiffness.copy()
    noisy[:, 2] += 200.0 * np.random.default_rng(0).standard_normal(50)
    assert 0.0 < stiffness_force_correlation(noisy, force, ("z",)) < 0.9
    assert stiffness_force_correlation(np.full((50, 3), 800.0), force, ("z",)) is None  # a constant
    assert stiffness_force_correlation(stiffness, force, ("Kp", "Ki")) is None  # force gains, no axis
    assert stiffness_force_correlation(stiffness[:2], force[:2], ("z",)) is None
    # x and z pooled: x's stiffness is held while its force varies, so the pooled r is below z's alone
    force[:, 0] = 3.0 * np.sin(6 * t)
    assert stiffness_force_correlation(stiffness, force, ("x", "z")) < 0.99


def test_episodes_record_how_the_stiffness_follows_the_force(tmp_path) -> None:
    from vilc_tasks.bench.episodes import STIFFNESS_FORCE_R

    profile = toy_profile(agents=("stiff", "force_scheduled"), seeds=(0,), eval_episodes=1)
    run_benchmark(profile, tmp_path, progress=False, log=lambda m: None)
    recs = {r["agent"]: r for r in read_records(tmp_path / RESULTS_FILE)}
    assert STIFFNESS_FORCE_R not in recs["stiff"]["metrics"]  # a constant stiffness follows nothing
    assert recs["force_scheduled"]["metrics"][STIFFNESS_FORCE_R] > 0.5  # scheduled on the sensed force

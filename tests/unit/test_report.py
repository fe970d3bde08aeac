"""Leaderboard report on synthetic records (no simulator): fixed-reference scores, bootstrap
intervals, samples-to-match off fine-tuning curves, transfer table and the group report."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import numpy as np
import pytest

from vilc_tasks.bench.report import write_group_report, write_report
from vilc_tasks.bench.statistics import bootstrap_ci, curve_samples_to_match, geometric_mean_ci
from vilc_tasks.bench.summary import overall_scores, summarise, training_curve
from vilc_tasks.bench.tables import leaderboard_markdown as generic_markdown
from vilc_tasks.study.report import REPORT
from vilc_tasks.study.tables import match_targets

TASK_A, TASK_B, TASK_C = "vilc/CartesianCompliance-v0", "vilc/FallingObject-v0", "vilc/Push-v0"


def leaderboard_markdown(records: Sequence[Dict[str, Any]]) -> str:
    """The leaderboard as the study's profiles print it: the generic tables and the study's own."""
    return generic_markdown(records, extras=REPORT)


def rec(agent: str, task: str, seed: int, ret: float, *, curve: Optional[Sequence[tuple]] = None,
        **extra: Any) -> Dict[str, Any]:
    """An "ok" record as run_entry writes it, with a fixed 100-step episode."""
    stats = {"curve": [{"samples": n, "return_mean": r} for n, r in curve]} if curve else {}
    return {"status": "ok", "agent": agent, "task": task, "seed": seed, "return_mean": ret,
            "mean_cost_mean": -ret / 100, "metrics": {}, "samples": extra.pop("samples", 0),
            "wall_time_s": 1.0, "episodes": [], "train_stats": stats, **extra}


def test_an_outlier_baseline_no_longer_hides_the_others() -> None:
    # A compliant baseline 300x worse than the rest: min-max put stiff and sac both at ~1.00.
    records = [rec("compliant", TASK_A, s, -63_205.0 + s) for s in range(3)]
    records += [rec("stiff", TASK_A, s, -224.0 + s) for s in range(3)]
    records += [rec("sac", TASK_A, s, -35.9 + 0.1 * s) for s in range(3)]
    rows = {s.agent: s for s in summarise(records)[TASK_A]}
    assert {s.reference for s in rows.values()} == {"stiff"}  # the better fixed-stiffness baseline
    assert rows["stiff"].cost_ratio.mean == pytest.approx(1.0)
    assert rows["sac"].cost_ratio.mean == pytest.approx(35.8 / 223.0, rel=1e-6)  # 6x cheaper, visibly
    assert rows["compliant"].cost_ratio.mean == pytest.approx(63_204.0 / 223.0, rel=1e-6)
    assert [s.agent for s in summarise(records)[TASK_A]] == ["sac", "stiff", "compliant"]
    md = leaderboard_markdown(records)
    overall = md.split("## Overall")[1].split("\n## ")[0]
    assert "| *reference* | stiff |" in overall and "| sac | 0.16 |" in overall


def test_force_tracking_tasks_fall_back_to_the_hand_set_law() -> None:
    task = "vilc/SweepForceTracking-v0"
    records = [rec("adaptive", task, 0, -6.0, metrics={"force_mse": 0.28}),
               rec("pilco", task, 0, -3.0, metrics={"force_mse": 0.2})]
    rows = {s.agent: s for s in summarise(records)[task]}
    assert rows["pilco"].reference == "adaptive" and rows["pilco"].cost_ratio.mean == pytest.approx(0.5)
    md = leaderboard_markdown(records)
    force = md.split("## Force tracking")[1].split("\n## ")[0]
    # the thesis's figures beside ours: 0.26 N^2 hand-set, 0.18 N^2 PILCO on VIC-force
    assert "| adaptive | 0.28 | 0.26 |" in force and "| pilco | 0.2 | 0.18 |" in force


def test_hfmc_has_a_learnt_settling_figure_and_no_hand_set_one() -> None:
    # ch. 9.3: HFMC with PILCO's gains settles in 0.32 s; the thesis gives no hand-set time
    task = "vilc/SweepForceTracking-HFMC-v0"
    metrics = {"force_mse": 0.3, "time_to_steady_state_s": 0.5}
    records = [rec(agent, task, 0, -6.0, metrics=metrics) for agent in ("adaptive", "pilco", "pilco-feedback")]
    force = leaderboard_markdown(records).split("## Force tracking")[1].split("\n## ")[0]
    rows = {line.split(" | ")[1]: line.split(" | ") for line in force.splitlines() if line.startswith("| SweepForce")}
    header = next(line for line in force.splitlines() if line.startswith("| Task")).split(" | ")
    settle = header.index("time_to_steady_state_s (thesis)")
    mse = header.index("force_mse (thesis)")
    assert rows["adaptive"][settle] == "" and rows["adaptive"][mse] == "0.28"
    for agent in ("pilco", "pilco-feedback"):
        assert rows[agent][settle] == "0.32" and rows[agent][mse] == "0.14"


def test_bootstrap_interval_contains_the_mean_narrows_with_seeds_and_is_reproducible() -> None:
    rng = np.random.default_rng(3)
    few, many = rng.normal(-10.0, 2.0, 5), rng.normal(-10.0, 2.0, 80)
    a, b = bootstrap_ci(few), bootstrap_ci(many)
    assert a.lo < a.mean < a.hi and b.lo < b.mean < b.hi
    assert a.mean == pytest.approx(few.mean())
    assert (b.hi - b.lo) < (a.hi - a.lo)
    assert bootstrap_ci(few) == a  # fixed seed: the same report every time
    one = bootstrap_ci([-4.0])
    assert one.mean == -4.0 and not one.has_interval


def test_overall_geometric_mean_with_a_stratified_bootstrap() -> None:
    per_task = [[0.5, 0.6, 0.4], [2.0, 1.8, 2.2]]
    est = geometric_mean_ci(per_task)
    assert est.mean == pytest.approx(math.sqrt(0.5 * 2.0)) and est.n == 2
    assert est.lo < est.mean < est.hi
    assert geometric_mean_ci(per_task) == est
    # a single-seed task enters as a constant and still leaves an interval from the other
    mixed = geometric_mean_ci([[0.5], [2.0, 1.8, 2.2]])
    assert mixed.mean == pytest.approx(1.0) and mixed.has_interval

    records = [rec(a, t, s, r + s) for t, base in ((TASK_A, -100.0), (TASK_B, -10.0))
               for a, r in (("stiff", base), ("sac", base / 2)) for s in range(3)]
    scores = {o.agent: o.aggregate for o in overall_scores(summarise(records))}
    assert scores["stiff"].mean == pytest.approx(1.0, abs=1e-9) and scores["sac"].mean < 0.6


def test_samples_to_match_mpvic_read_off_the_fine_tuning_curves() -> None:
    curves = [training_curve(rec("sac-finetune", TASK_B, 0, 0, curve=[(0, -90), (10_000, -60), (20_000, -40)])),
              training_curve(rec("sac-finetune", TASK_B, 1, 0, curve=[(0, -80), (10_000, -45), (20_000, -30)]))]
    assert curves[0][0] == (0.0, -90.0)
    match = curve_samples_to_match(curves, target=-50.0)
    assert match.per_seed == (20_000.0, 10_000.0) and match.estimate.mean == 15_000.0
    never = curve_samples_to_match(curves, target=-10.0)
    assert never.reached == 0 and never.budget == 20_000.0

    records = [rec("mpvic", TASK_B, s, -50.0, transferred=True, trained_on=TASK_A, source_samples=20_000)
               for s in (0, 1)]
    records += [rec("sac", TASK_B, s, -90.0, transferred=True, trained_on=TASK_A) for s in (0, 1)]
    records += [rec("sac-finetune", TASK_B, s, c[-1][1], curve=c, fine_tuned_from="sac", samples=20_000)
                for s, c in enumerate(curves)]
    records += [rec("pets-finetune", TASK_B, 0, -70.0, curve=[(0, -90), (5_000, -70)], fine_tuned_from="pets",
                    samples=5_000)]
    md = leaderboard_markdown(records)
    transfer = md.split("## Transfer and fine-tuning")[1].split("\n## ")[0]
    sac_ft = next(line for line in transfer.splitlines() if "| sac-finetune |" in line)
    # 15 000 samples = 0.15 x 1e5 (t-interval over 2 seeds, 0.15 +- 12.706 x 0.05, cut at 0),
    # beside the thesis's 38.6 x 1e5 on task b
    assert "| 0.15 [0, 0.785] | 38.60 (x1e4 read: 3.86) |" in sac_ft
    assert "> budget (0.05)" in next(line for line in transfer.splitlines() if "| pets-finetune |" in line)
    mpvic = next(line for line in transfer.splitlines() if "| mpvic |" in line)
    assert "| 0 | 0 |" in mpvic  # transferred, matches itself with no extra samples; thesis: 0


def test_a_fine_tuning_target_set_by_a_failing_mpvic_is_marked() -> None:
    """MPVIC costing more than the reference on every seed sets a target that says little about
    transfer: the fine-tuning's cell says so."""
    records = [rec("stiff", TASK_B, s, -50.0 - s) for s in (0, 1, 2)]
    records += [rec("mpvic", TASK_B, s, -100.0 - s, transferred=True, trained_on=TASK_A) for s in (0, 1, 2)]
    records += [rec("sac-finetune", TASK_B, s, -60.0, curve=[(0, -120), (10_000, -60)], fine_tuned_from="sac",
                    samples=10_000) for s in (0, 1, 2)]
    transfer = leaderboard_markdown(records).split("## Transfer and fine-tuning")[1].split("\n## ")[0]
    row = next(line for line in transfer.splitlines() if "| sac-finetune |" in line)
    assert "(target: mpvic failing, 1.98 of the reference's cost)" in row  # 301 / 153
    records[3:6] = [rec("mpvic", TASK_B, s, -45.0 - s, transferred=True, trained_on=TASK_A) for s in (0, 1, 2)]
    transfer = leaderboard_markdown(records).split("## Transfer and fine-tuning")[1].split("\n## ")[0]
    assert "failing" not in next(line for line in transfer.splitlines() if "| sac-finetune |" in line)


def write_results(folder: Path, records: Sequence[Dict[str, Any]]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))


def test_group_report_lists_a_missing_member_as_pending(tmp_path) -> None:
    from vilc_tasks.bench.profiles import get_profile
    from vilc_tasks.bench.records import entry_protocol

    profile = get_profile("reference-ch10")
    records = [rec(a, TASK_C, 0, r) for a, r in (("stiff", -20.0), ("compliant", -80.0))]
    for r in records:  # made as the profile makes them
        r["protocol"] = entry_protocol(profile, r["agent"], r["task"], r["seed"])
    stale = rec("stiff", TASK_C, 1, -5.0)  # made with another budget: pending, not shown
    stale["protocol"] = {**entry_protocol(profile, "stiff", TASK_C, 1), "budget": 123}
    write_results(tmp_path / "reference-ch10", records + [stale])
    readme = write_group_report(tmp_path, ["reference-ch10", "reference-ch11", "custom"], "Reference runs",
                                plots=False)
    text = readme.read_text()
    assert readme == tmp_path / "README.md" and text.startswith("# Reference runs")
    ch10 = text.split("## reference-ch10")[1].split("\n## ")[0]
    assert "### Overall" in ch10 and "| *reference* | stiff |" in ch10
    assert "[reference-ch10/leaderboard.md](reference-ch10/leaderboard.md)" in ch10
    assert "### Pending" in ch10 and "devilc" in ch10  # the profile's entries not run yet
    assert "- Push: stiff, seeds 1, 2, 3, 4\n" in ch10  # seed 1's record was made otherwise: pending
    assert "Pending: no results yet" in text.split("## reference-ch11")[1]
    assert "Pending: no results yet" in text.split("## custom")[1]
    assert (tmp_path / "reference-ch10" / "leaderboard.md").exists()
    assert not (tmp_path / "reference-ch11").exists()


def test_report_keeps_working_on_a_half_written_results_file(tmp_path) -> None:
    write_results(tmp_path, [rec("stiff", TASK_C, 0, -20.0)])
    with open(tmp_path / "results.jsonl", "a") as fh:
        fh.write('{"agent": "sac", "ta')
    report = write_report(tmp_path, plots=False)
    assert "| stiff |" in report.markdown and "No results yet" not in report.markdown


def test_learning_curves_plot_bands_for_fine_tuning_and_episode_costs(tmp_path, monkeypatch) -> None:
    from vilc_tasks.bench.plots import band, plot_learning_curves, sample_curves

    records = [rec("sac-finetune", TASK_B, s, 0.0, curve=[(0, -90 + s), (10, -60 + 2 * s), (20, -40 - s)])
               for s in range(4)]
    records.append({**rec("devilc", TASK_B, 0, 0.0), "train_stats": {"episode_costs": [-4.0, -2.0, -1.0]}})
    x, runs = sample_curves(records)[TASK_B]["sac-finetune"]
    assert list(x) == [0.0, 10.0, 20.0] and runs.shape == (4, 3)
    lo, hi = band(runs)
    assert np.all(lo <= runs.mean(0)) and np.all(runs.mean(0) <= hi)
    assert np.array_equal(band(runs[:2])[0], runs[:2].min(0))  # under 3 seeds: the range
    path = plot_learning_curves(records, tmp_path)[TASK_B]
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    from matplotlib.figure import Figure
    saved: List[Figure] = []
    monkeypatch.setattr(Figure, "savefig", lambda fig, *a, **k: saved.append(fig))
    plot_learning_curves(records, tmp_path, {TASK_B: {"mpvic (evaluated)": -55.0}})
    samples_ax = saved[0].axes[0]
    flat = [line for line in samples_ax.get_lines() if line.get_label() == "mpvic (evaluated)"]
    assert len(flat) == 1 and list(flat[0].get_ydata()) == [-55.0, -55.0]
    assert "mpvic (evaluated)" in [t.get_text() for t in samples_ax.get_legend().get_texts()]


def test_learning_episodes_table_sets_each_training_episode_against_the_evaluated_baselines() -> None:
    costs = {0: [400.0, 6.0, 3.0], 1: [500.0, 8.0, 2.0], 2: [450.0, 7.0, 4.0]}
    kinds = ["random", "policy", "policy"]
    records = [rec("devilc", TASK_B, s, -5.0 - s, samples=300,
                   train_stats={"episode_costs": c, "episode_kinds": kinds}) for s, c in costs.items()]
    records += [rec("stiff", TASK_B, s, -4.0) for s in range(3)]
    records += [rec("compliant", TASK_B, s, -1300.0 + s) for s in range(3)]
    records += [rec("sac", TASK_B, s, -9.0, samples=1000) for s in range(3)]  # learns in steps: not listed
    md = leaderboard_markdown(records)
    table = md.split("Training episodes: the summed cost")[1].split("\n\n")[1]
    lines = table.splitlines()
    assert lines[0] == "| Episode | devilc (3 seeds) |"
    assert lines[2].startswith("| 1 (random) | 450 [") and lines[4].startswith("| 3 | 3.00 [")
    assert "| evaluated: stiff | 4.00 [4.00, 4.00] |" in lines
    assert "| evaluated: devilc | 6.00 [" in table and "| evaluated: compliant | 1299 [" in table
    assert "sac" not in table
    pilco = [rec("pilco", TASK_C, s, -3.0, samples=90, train_stats={"episode_force_mse": [1.0, 0.4, 0.2],
                                                                   "episode_random": [True, False, False]})
             for s in range(2)]
    assert "| 1 (random) | 1.00 [1.00, 1.00] |" in leaderboard_markdown(pilco)
    # a task with no episode learner has no such table
    assert "Training episodes" not in leaderboard_markdown([r for r in records if r["agent"] != "devilc"])


def test_median_episode_cost_shows_a_mean_dominated_by_a_few_failed_episodes() -> None:
    episodes = [{"return": -2.0}] * 18 + [{"return": -2000.0}] * 2  # 2 failed drops of 20
    records = [rec("devilc", TASK_B, s, -201.8, episodes=episodes, samples=300) for s in range(3)]
    records += [rec("stiff", TASK_B, s, -4.0, episodes=[{"return": -4.0}] * 20) for s in range(3)]
    rows = {s.agent: s for s in summarise(records)[TASK_B]}
    assert rows["devilc"].median_episode_cost == pytest.approx(2.0) and rows["stiff"].median_episode_cost == 4.0
    assert rows["devilc"].cost_ratio.mean == pytest.approx(201.8 / 4.0)
    table = leaderboard_markdown(records).split("## vilc/FallingObject-v0")[1]
    assert "| Agent | Return | Cost / ref | Median cost |" in table
    assert "| devilc | -202 [-202, -202] | 50.45 [50.45, 50.45] | 2.00 |" in table
    assert math.isnan(summarise([rec("stiff", TASK_B, 0, -4.0)])[TASK_B][0].median_episode_cost)  # no episodes


def test_fine_tuning_curves_are_read_against_mpvic_on_their_own_evaluation_episodes() -> None:
    """Each seed's curve, evaluated on that seed's first evaluation episode, is compared with
    MPVIC's return on that episode, not with its mean over all episodes nor over every seed's
    curve episodes: seed 0's first episode is hard (MPVIC -70 there), seed 1's is easy (-40), MPVIC
    averages -50, and both fine-tunings reach -65 at 10 000 samples and -60 at 20 000."""
    firsts = {0: -70.0, 1: -40.0}

    def episodes(seed: int) -> List[Dict[str, Any]]:
        return [{"reset_seed": 1000 * seed + i, "return": r} for i, r in enumerate((firsts[seed], -45.0, -65.0))]

    records = [rec("mpvic", TASK_B, s, -50.0, transferred=True, trained_on=TASK_A, episodes=episodes(s))
               for s in (0, 1)]
    records += [rec("sac-finetune", TASK_B, s, -65.0, curve=[(0, -90), (10_000, -65), (20_000, -60)],
                    fine_tuned_from="sac", samples=20_000) for s in (0, 1)]
    for r in records[2:]:
        r["train_stats"]["curve_reset_seeds"] = [1000 * r["seed"]]
    rows = {s.agent: s for s in summarise(records)[TASK_B]}
    assert rows["mpvic"].return_on([0, 1000]) == -55.0 and math.isnan(rows["mpvic"].return_on([5]))
    assert rows["sac-finetune"].curve_reset_seeds == ((0,), (1000,))
    # the learning-curve plot's target line: MPVIC on the curves' episodes, (-70 - 40) / 2
    assert match_targets(summarise(records)) == {TASK_B: {"mpvic (evaluated, the curves' episodes)": -55.0}}

    def cell(recs: List[Dict[str, Any]]) -> str:
        md = leaderboard_markdown(recs)
        line = next(x for x in md.split("## Transfer and fine-tuning")[1].splitlines() if "| sac-finetune |" in x)
        return line.split("|")[6].strip()

    # seed 0 reaches -70 at 10 000 samples, seed 1 never reaches -40: the mean counts seed 1 at
    # its budget (against the pooled -55 or the mean -50 neither seed would reach it)
    assert cell(records) == "> 0.15 (1/2 seeds)"
    firsts[1] = -62.0  # now seed 1 reaches it at 20 000: every seed does, mean 15 000
    records[1]["episodes"] = episodes(1)
    assert cell(records).startswith("0.15 ["), cell(records)
    # a curve that records no episodes is read against MPVIC's mean (-50), in the table and the
    # plot alike: the line averages seed 0's -70 with seed 1's -50
    del records[3]["train_stats"]["curve_reset_seeds"]
    assert match_targets(summarise(records)) == {TASK_B: {"mpvic (evaluated, the curves' episodes)": -60.0}}
    del records[2]["train_stats"]["curve_reset_seeds"]  # records without the seeds: the mean (-50), as before
    assert cell(records) == "> budget (0.2)"
    assert match_targets(summarise(records)) == {TASK_B: {"mpvic (evaluated, the curves' episodes)": -50.0}}


def test_an_episode_that_never_settles_counts_at_its_end_not_as_infinity() -> None:
    """Time to steady state is inf in an episode whose force is still off at the end: the seed's
    figure counts that episode at its end (50 steps x 0.1 s) and ``settled`` says how many
    settled; a seed with no such episode keeps its recorded mean; the claims read the same."""
    from vilc_tasks.bench.summary import seed_metric
    from vilc_tasks.study.claims import Claim, check

    task = "vilc/SweepForceTracking-HFMC-v0"

    def force_rec(agent: str, seed: int, times: Sequence[float]) -> Dict[str, Any]:
        eps = [{"reset_seed": i, "return": -1.0, "length": 50, "metrics": {"time_to_steady_state_s": t}}
               for i, t in enumerate(times)]
        return rec(agent, task, seed, -1.0, episodes=eps, trace={"dt": 0.1},
                   metrics={"force_mse": 0.2, "time_to_steady_state_s": float(np.mean(times))})

    records = [force_rec("pilco", 0, [1.0, math.inf, 2.0, 1.0]), force_rec("pilco", 1, [1.0, 1.0, 1.0, 1.0]),
               force_rec("pilco", 2, [3.0, 3.0, math.inf, math.inf])]
    del records[2]["trace"]  # only the first seed keeps a trace: the period comes from another record
    records += [force_rec("adaptive", s, [0.4, 0.4, 0.4, 0.4]) for s in range(3)]
    assert seed_metric(records[0], "time_to_steady_state_s") == pytest.approx((1 + 5 + 2 + 1) / 4)
    assert seed_metric(records[1], "time_to_steady_state_s") == 1.0
    assert seed_metric(records[0], "settled") == 0.75 and seed_metric(records[2], "settled") == 0.5
    assert seed_metric(records[2], "time_to_steady_state_s") == math.inf  # no period known
    assert seed_metric(records[2], "time_to_steady_state_s", dt=0.1) == 4.0
    rows = {s.agent: s for s in summarise(records)[task]}
    t = rows["pilco"].metrics["time_to_steady_state_s"]
    assert t.n == 3 and t.mean == pytest.approx(((9 / 4) + 1 + 4) / 3)  # no seed dropped as infinite
    assert rows["pilco"].metrics["settled"].mean == pytest.approx(0.75)
    force = leaderboard_markdown(records).split("## Force tracking")[1].split("\n## ")[0]
    assert "settled" in force.splitlines()[4] and "never settles counts at its end" in force
    v = check(Claim("ch. 9", "sooner", task, "time_to_steady_state_s", "pilco", "adaptive"), records)
    # the claim reads the same per-seed figures: 9/4, 1 and 4 s against 0.4 s, paired by seed
    assert v.seeds == (3, 3) and v.ratio == pytest.approx(float(np.exp(np.mean(np.log([9 / 4 / 0.4, 2.5, 10.0])))))
    assert v.worst == (4.0, 0.4) and v.verdict == "not resolved"  # 3 seeds this spread apart cannot tell

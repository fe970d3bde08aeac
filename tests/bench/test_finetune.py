"""Ch. 11's protocol on the real sim: SAC and PETS learnt on task a through CommonStiffness,
transferred to another task with no retraining, then fine-tuned there in evaluated chunks;
MPVIC learnt on task a's training mode; the leaderboard's transfer table from those records."""
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[2] / ".numba_cache"))

from vilc_tasks.bench.driver import run_benchmark  # noqa: E402
from vilc_tasks.bench.profiles import FineTune, Profile  # noqa: E402
from vilc_tasks.bench.records import RESULTS_FILE, read_records  # noqa: E402
from vilc_tasks.bench.report import write_report  # noqa: E402
from vilc_tasks.bench.transfer import model_path  # noqa: E402
from vilc_tasks.study.report import REPORT  # noqa: E402

SOURCE, TARGET = "vilc/CartesianCompliance-v0", "vilc/FallingObject-v0"
ENV = {"horizon": 20, "hard_reset": False}
PLANNER = {"hidden": (16,), "population": 20, "elites": 4, "iterations": 2, "particles": 5, "max_epochs": 2}


def finetune_profile() -> Profile:
    return Profile(
        name="finetune", description="ch. 11 in miniature", tasks=(SOURCE, TARGET),
        agents=("mpvic", "sac", "pets", "sac-finetune", "pets-finetune"), seeds=(0,), eval_episodes=2,
        train_budget=0, agent_budgets={"mpvic": 40, "sac": 60, "pets": 40},
        env_kwargs={SOURCE: dict(ENV), TARGET: dict(ENV)},
        agent_kwargs={"sac": {"learning_starts": 40, "eval_freq": 0, "net_arch": (16, 16), "batch_size": 16},
                      "pets": dict(PLANNER), "mpvic": dict(PLANNER, explore_particles=5)},
        transfer_source=SOURCE, transfer_agents=("mpvic", "sac", "pets"), common_agents=("sac", "pets"),
        transfer_env_kwargs=dict(ENV, force_profile="train"),
        source_env_kwargs={"sac": dict(ENV), "pets": dict(ENV)},
        finetune={"sac-finetune": FineTune("sac", 40, 20, curve_episodes=1),
                  "pets-finetune": FineTune("pets", 40, 20, curve_episodes=1)},
        checkpoints=True, report=REPORT,
    )


def test_transfer_then_finetune_on_another_task(tmp_path) -> None:
    summary = run_benchmark(finetune_profile(), tmp_path, progress=False, log=lambda m: None)
    assert not summary.failed, summary.failed
    records = {(r["agent"], r["task"]): r for r in read_records(tmp_path / RESULTS_FILE)}
    # fine-tunings run on the other task only; each source model was learnt once and kept
    assert set(records) == {(a, t) for a in ("mpvic", "sac", "pets") for t in (SOURCE, TARGET)} | {
        ("sac-finetune", TARGET), ("pets-finetune", TARGET)}
    for agent in ("sac", "pets"):
        assert model_path(agent, 0, tmp_path / "models").exists()
        moved = records[(agent, TARGET)]
        assert moved["transferred"] and moved["samples"] == 0 and moved["trained_on"] == SOURCE
        assert moved["common_stiffness"] and moved["adapted_dofs"] == ["x", "y", "z"]
        tuned = records[(f"{agent}-finetune", TARGET)]
        assert tuned["fine_tuned_from"] == agent and tuned["samples"] == 40
        curve = tuned["train_stats"]["curve"]
        assert [p["samples"] for p in curve] == [0, 20, 40]
        # the curve's first point is the transferred agent on the first evaluation seed: the
        # same seed, the same policy, the same return as the transfer entry's first episode
        assert curve[0]["return_mean"] == moved["episodes"][0]["return"]
        assert len(tuned["train_stats"]["chunks"]) == 2
    # nothing of the fine-tunings' chunk files is left once their entries are recorded
    assert not any((tmp_path / "checkpoints").glob("*finetune*"))
    # the transfer table, from these records: every transferred and fine-tuned row, the extra
    # samples to MPVIC's evaluated return read on each fine-tuning's curve
    page = write_report(tmp_path, plots=False, profile=finetune_profile()).markdown
    table = page[page.index("## Transfer and fine-tuning"):].split("\n\n")[2].splitlines()
    rows = {tuple(c.strip() for c in line.strip("|").split("|")[:3]): line for line in table[2:]}
    assert set(rows) == {("CartesianCompliance", a, "learnt here") for a in ("mpvic", "sac", "pets")} | {
        ("FallingObject", a, "from CartesianCompliance") for a in ("mpvic", "sac", "pets")} | {
        ("FallingObject", f"{a}-finetune", f"fine-tuned from {a}") for a in ("sac", "pets")}
    mpvic_returns = {e["reset_seed"]: e["return"] for e in records[("mpvic", TARGET)]["episodes"]}
    for agent in ("sac", "pets"):
        cell = rows[("FallingObject", f"{agent}-finetune", f"fine-tuned from {agent}")].split("|")[6].strip()
        stats = records[(f"{agent}-finetune", TARGET)]["train_stats"]
        assert stats["curve_reset_seeds"] == [records[("mpvic", TARGET)]["episodes"][0]["reset_seed"]]
        # read against MPVIC's return on the curve's own evaluation episode
        target = mpvic_returns[stats["curve_reset_seeds"][0]]
        # from the first point where the curve stays at or above it
        curve = [(p["samples"], p["return_mean"]) for p in stats["curve"]]
        stays = [n for i, (n, _) in enumerate(curve) if all(r >= target for _, r in curve[i:])]
        assert cell == (f"{stays[0] / 1e5:.3g}" if stays else "> budget (0.0004)"), (agent, cell, curve, target)

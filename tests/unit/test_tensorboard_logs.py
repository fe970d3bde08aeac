"""TensorBoard logs of the learners' training (``tensorboard_log``, ``vilc-bench --tensorboard``):
what each learner logs, that logging changes no learnt result, and that it changes no record."""
from __future__ import annotations

import importlib.util
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Tuple, Type

import gymnasium as gym
import numpy as np
import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from vilc_tasks.agents.base import Agent
from vilc_tasks.agents.devilc import DevilcAgent
from vilc_tasks.agents.mpvic import MPVICAgent
from vilc_tasks.agents.oracle import OracleAgent
from vilc_tasks.agents.pets import PETSAgent
from vilc_tasks.agents.pilco import PILCOAgent
from vilc_tasks.agents.registry import agent_class, agent_names
from vilc_tasks.agents.sac import SACAgent
from vilc_tasks.agents.training_log import EPISODE_RETURN, TrainingLog
from vilc_tasks.agents.tuned import TunedStiffnessAgent
from vilc_tasks.bench import Profile, run_benchmark
from vilc_tasks.bench.cli import build_parser
from vilc_tasks.bench.entries import tensorboard_folder
from vilc_tasks.bench.plans import entry_plan, tensorboard_logs, validate_profile
from vilc_tasks.bench.profiles import FineTune
from vilc_tasks.bench.records import RESULTS_FILE
from vilc_tasks.toys.contact import ForceContactToyEnv
from vilc_tasks.toys.impedance import ImpedanceToy

# The bench's toy env lives with the agent-protocol tests; load it by path so this works in any pytest import mode.
_spec = importlib.util.spec_from_file_location("_vilc_toy_env", Path(__file__).with_name("test_agents_protocol.py"))
_toy = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_toy)
TOY_ID = _toy.TOY_ID

SMALL_MPC = dict(hidden=(16,), population=20, elites=4, iterations=2, particles=5, max_epochs=2)
SMALL_TUNED = dict(grid=3, refine=1, refine_axis=0, search_episodes=1)


@pytest.fixture(autouse=True)
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def pulse_toy() -> ImpedanceToy:
    return ImpedanceToy(dofs=("z",), force_profile="step", force=(0.0, 0.0, 10.0), t_on=0.5, t_off=1.0, horizon=20)


def scalars(folder: Path) -> Dict[str, List[Tuple[int, float]]]:
    """Every scalar tag of the event files below ``folder`` -> its (step, value) pairs by step
    (a fine-tuning's chunks write one file each, named by time and process, so file order says nothing)."""
    out: Dict[str, List[Tuple[int, float]]] = {}
    for events in folder.rglob("events.out.tfevents*"):
        acc = EventAccumulator(str(events), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            out.setdefault(tag, []).extend((e.step, e.value) for e in acc.Scalars(tag))
    return {tag: sorted(pairs, key=lambda pair: pair[0]) for tag, pairs in out.items()}


def without_timings(value: Any) -> Any:
    """Training statistics without the agents' timings (``*_seconds``)."""
    if isinstance(value, Mapping):
        return {k: without_timings(v) for k, v in value.items() if not k.endswith("_seconds")}
    if isinstance(value, (list, tuple)):
        return [without_timings(v) for v in value]
    return value


@dataclass(frozen=True)
class Case:
    """A small training of one learner, and what its logs must hold."""

    cls: Type[Agent]
    options: Dict[str, Any]
    env: Callable[[], gym.Env]
    budget: int
    episodes: Callable[[Dict[str, Any]], int]  # training episodes of a train's stats
    tags: Callable[[Dict[str, Any]], Dict[str, int]]  # tag -> how many values, from the stats


CASES = {
    "pets": Case(PETSAgent, SMALL_MPC, pulse_toy, 60, lambda s: s["episodes"],
                 lambda s: {"model/train_loss": s["fits"], "model/holdout_loss": s["fits"],
                            "planner/evaluations_per_step": s["episodes"] - 1,
                            "planner/best_objective": s["episodes"] - 1}),
    "mpvic": Case(MPVICAgent, SMALL_MPC, pulse_toy, 60, lambda s: s["episodes"],
                  lambda s: {"model/train_loss": s["fits"], "model/holdout_loss": s["fits"],
                             "planner/evaluations_per_step": s["episodes"] - 1,
                             "planner/disagreement_weight": len(s["eps"])}),
    "pilco": Case(PILCOAgent, dict(n_basis=5, max_points=40, gp_iterations=20, lbfgs_iterations=3, restarts=0,
                                   budget_unit="episodes"), ForceContactToyEnv, 4, lambda s: s["episodes"],
                  lambda s: {"gp/neg_log_marginal_likelihood": len(s["model_points"]),
                             "policy/predicted_cost": len(s["predicted_cost"]),
                             "train/episode_force_mse": s["episodes"]}),
    "devilc": Case(DevilcAgent, dict(n_random_episodes=1, search_evals=100, gp_iterations=20, final_search=True),
                   pulse_toy, 40, lambda s: s["episodes"],
                   lambda s: {"gp/neg_log_marginal_likelihood": len(s["gp_points"]),
                              "policy/predicted_cost": len(s["predicted_costs"])}),
    "sac": Case(SACAgent, dict(net_arch=(16, 16), batch_size=16, learning_starts=20, eval_freq=0), pulse_toy, 80,
                lambda s: s["episodes"], lambda s: {"train/actor_loss": 1}),
    "tuned": Case(TunedStiffnessAgent, SMALL_TUNED, pulse_toy, 0, lambda s: len(s["search"]), lambda s: {}),
    "oracle": Case(OracleAgent, dict(tuned=SMALL_TUNED), pulse_toy, 0, lambda s: len(s["search"]), lambda s: {}),
}


def test_every_learner_takes_the_option_and_none_logs_nothing() -> None:
    learners = {name for name in agent_names() if agent_class(name).learns}
    assert learners == set(CASES)
    for name in learners:
        assert agent_class(name)().config.tensorboard_log is None
    with pytest.raises(ValueError, match="tensorboard_log must be a folder path or None"):
        PETSAgent(tensorboard_log=3)
    assert PILCOAgent(tensorboard_log=Path("a") / "b").config.tensorboard_log == str(Path("a") / "b")
    log = TrainingLog()
    log.scalar("x", 1.0, 0)  # a log of no folder writes nothing, anywhere
    assert not log.enabled


@pytest.mark.parametrize("name", sorted(CASES))
def test_training_logs_its_episodes_and_fits_and_learns_the_same(name: str, tmp_path: Path) -> None:
    case = CASES[name]
    logged = case.cls(**case.options, tensorboard_log=str(tmp_path))
    stats = logged.train(case.env(), case.budget, 3)
    plain = case.cls(**case.options)
    assert without_timings(plain.train(case.env(), case.budget, 3)) == without_timings(stats)
    env = case.env()
    for seed in (11, 12):  # the same learnt policy: the same actions on probe observations
        obs, info = env.reset(seed=seed)
        logged.reset()
        plain.reset()
        assert np.array_equal(logged.act(obs, info), plain.act(obs, info))

    logs = scalars(tmp_path)
    returns = logs[EPISODE_RETURN]
    assert len(returns) == case.episodes(stats) > 1
    steps = [step for step, _ in returns]
    assert steps == sorted(steps) and steps[-1] == stats["samples"]
    for tag, count in case.tags(stats).items():  # stable-baselines3 logs its losses when it dumps: some of them
        logged_count = len(logs.get(tag, []))
        assert (logged_count >= count if name == "sac" else logged_count == count), (tag, logged_count, count)
    if "episode_returns" in stats:  # PETS: the returns it reports
        assert [v for _, v in returns] == pytest.approx(stats["episode_returns"], rel=1e-6)
    if "episode_costs" in stats:  # DEVILC: minus the costs it reports
        assert [v for _, v in returns] == pytest.approx([-c for c in stats["episode_costs"]], rel=1e-6)
        predicted = [v for _, v in logs["policy/predicted_cost"]]
        assert predicted == pytest.approx(stats["predicted_costs"], rel=1e-6)
    if "search" in stats:  # the tuned search: one episode per candidate here (search_episodes=1)
        assert [-v for _, v in returns] == pytest.approx([c["cost"] for c in stats["search"]], rel=1e-6)


def test_a_train_of_nothing_leaves_no_file(tmp_path: Path) -> None:
    agent = PETSAgent(**SMALL_MPC, tensorboard_log=str(tmp_path / "tb"))
    agent.train(pulse_toy(), 0, 0)
    assert not (tmp_path / "tb").exists()


# -- vilc-bench --tensorboard ---------------------------------------------------------------------
def records_of(out: Path) -> List[Dict[str, Any]]:
    """The records of the output folder ``out`` without their timings, the folder's path written
    ``<out>`` (a transfer agent's stats name its file there)."""
    volatile = {"train_time_s", "eval_time_s", "wall_time_s", "finished_at"}
    lines = (out / RESULTS_FILE).read_text().replace(str(out), "<out>").splitlines()
    return [{k: without_timings(v) for k, v in json.loads(line).items() if k not in volatile}
            for line in lines if line.strip()]


def toy_profile() -> Profile:
    return Profile(name="tb", description="logs", tasks=(TOY_ID,), agents=("stiff", "tuned", "sac"), seeds=(0,),
                   eval_episodes=1, train_budget=0, agent_budgets={"sac": 40},
                   env_kwargs={TOY_ID: {"horizon": 20}},
                   agent_kwargs={"tuned": dict(SMALL_TUNED),
                                 "sac": {"learning_starts": 30, "eval_freq": 0, "net_arch": (8,), "batch_size": 8}})


def test_the_flag_names_a_folder() -> None:
    assert build_parser().parse_args(["--tensorboard", "tb"]).tensorboard == Path("tb")
    assert build_parser().parse_args([]).tensorboard is None


def test_entry_plans_carry_the_folder_and_the_same_protocol(tmp_path: Path) -> None:
    profile = validate_profile(toy_profile())
    plain = entry_plan(profile, "tuned", TOY_ID, 0)
    with tensorboard_logs(tmp_path / "tb"):
        logged = entry_plan(profile, "tuned", TOY_ID, 0)
        baseline = entry_plan(profile, "stiff", TOY_ID, 0)
    assert entry_plan(profile, "tuned", TOY_ID, 0).tensorboard is None  # only within the block
    assert plain.tensorboard is None and logged.tensorboard == str((tmp_path / "tb").resolve())
    assert logged.protocol == plain.protocol
    assert tensorboard_folder(logged, agent_class("tuned")) == str(
        (tmp_path / "tb").resolve() / "tb" / "tuned-vilc_test_ToySpring-v0-seed0")
    assert tensorboard_folder(baseline, agent_class("stiff")) is None  # it learns nothing
    assert tensorboard_folder(plain, agent_class("tuned")) is None


def test_a_run_with_logs_writes_each_learners_logs_and_the_same_records(tmp_path: Path) -> None:
    quiet = dict(progress=False, log=lambda m: None)
    run_benchmark(toy_profile(), tmp_path / "plain", **quiet)
    with tensorboard_logs(tmp_path / "tb"):
        run_benchmark(toy_profile(), tmp_path / "logged", **quiet)
    plain = records_of(tmp_path / "plain")
    assert len(plain) == 3 and records_of(tmp_path / "logged") == plain
    runs = tmp_path / "tb" / "tb"
    assert sorted(p.name for p in runs.iterdir()) == ["sac-vilc_test_ToySpring-v0-seed0",
                                                      "tuned-vilc_test_ToySpring-v0-seed0"]
    for run in runs.iterdir():
        assert scalars(run)[EPISODE_RETURN]


def test_a_fine_tuning_logs_every_chunk_on_one_curve_and_the_same_records(tmp_path: Path) -> None:
    """PETS learnt on one toy task (its source learning logged on the source task), bound to
    another and fine-tuned there in two chunks: the chunks' episodes continue one curve."""
    source, target = "vilc_test/ImpedanceToy-v0", "vilc_test/ImpedanceToyCalm-v0"
    for task, force in ((source, "step"), (target, "none")):
        if task not in gym.registry:
            gym.register(task, entry_point="vilc_tasks.toys.impedance:ImpedanceToy",
                         kwargs={"dofs": ("z",), "force_profile": force, "horizon": 20})
    profile = Profile(name="tbft", description="fine-tuning logs", tasks=(source, target),
                      agents=("pets", "pets-finetune"), seeds=(0,), eval_episodes=1, train_budget=0,
                      agent_budgets={"pets": 40}, agent_kwargs={"pets": dict(SMALL_MPC)},
                      transfer_source=source, transfer_agents=("pets",),
                      finetune={"pets-finetune": FineTune("pets", 40, 20, curve_episodes=1)})
    quiet = dict(progress=False, log=lambda m: None)
    run_benchmark(profile, tmp_path / "plain", **quiet)
    with tensorboard_logs(tmp_path / "tb"):
        run_benchmark(profile, tmp_path / "logged", **quiet)
    plain = records_of(tmp_path / "plain")
    assert len(plain) == 3 and records_of(tmp_path / "logged") == plain
    runs = tmp_path / "tb" / "tbft"
    assert sorted(p.name for p in runs.iterdir()) == ["pets-finetune-vilc_test_ImpedanceToyCalm-v0-seed0",
                                                      "pets-vilc_test_ImpedanceToy-v0-seed0"]
    source_logs = scalars(runs / "pets-vilc_test_ImpedanceToy-v0-seed0")  # the source model's 40 steps
    assert [step for step, _ in source_logs[EPISODE_RETURN]] == [20, 40]
    logs = scalars(runs / "pets-finetune-vilc_test_ImpedanceToyCalm-v0-seed0")
    assert [step for step, _ in logs[EPISODE_RETURN]] == [20, 40]
    assert [step for step, _ in logs["model/train_loss"]] == [20, 40]  # each chunk's final fit

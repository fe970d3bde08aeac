"""The leaderboard's executor tests' setup: a tiny profile on the robosuite sim and how records compare.

A module of its own (not ``conftest``), so that the tests import it by a name no other test
folder's ``conftest`` shadows when pytest collects several folders at once.
"""
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(__file__).resolve().parents[2] / ".numba_cache"))

from vilc_tasks.bench.profiles import Profile  # noqa: E402

# A cheap stiffness task (about 8 ms per env step) and Push, whose contacts amplify any
# difference in the last bit; 20-step episodes, soft resets (hard_reset=False rebuilds no MuJoCo
# model per episode and gives the same episodes).
TASKS = ("vilc/FallingObject-v0", "vilc/Push-v0")
ENV = {"horizon": 20, "hard_reset": False}
BASELINES = ("compliant", "stiff", "force_scheduled")
SMALL_MPC = {"hidden": (16,), "population": 20, "elites": 4, "iterations": 2, "particles": 5, "max_epochs": 2}
# Fields that may differ between executors: timings, where the entry ran and on what kernels (a
# Ray worker may be another machine), the write time (and, inside train_stats, the agents' own
# timings: see comparable).
VOLATILE = ("train_time_s", "eval_time_s", "wall_time_s", "finished_at", "host", "machine", "executor", "attempts")


def tiny_profile(**changes) -> Profile:
    """Baselines, a 200-step SAC and a small PETS on two tasks, 2 seeds, one 20-step episode;
    with checkpoints (SAC, PETS), as the long profiles have."""
    fields = dict(
        name="tiny", description="executor tests", tasks=TASKS, agents=BASELINES + ("sac", "pets"), seeds=(0, 1),
        eval_episodes=1, train_budget=0, agent_budgets={"sac": 200, "pets": 40},
        env_kwargs={t: dict(ENV) for t in TASKS}, checkpoints=True,
        agent_kwargs={"sac": {"learning_starts": 180, "eval_freq": 0, "net_arch": (16, 16), "batch_size": 16},
                      "pets": dict(SMALL_MPC)},
    )
    fields.update(changes)
    return Profile(**fields)


def transfer_profile() -> Profile:
    """MPVIC learnt on CartesianCompliance's training mode once per seed, reused on it and FallingObject."""
    tasks = ("vilc/FallingObject-v0", "vilc/CartesianCompliance-v0")
    return tiny_profile(
        tasks=tasks, env_kwargs={t: dict(ENV) for t in tasks},
        agents=("mpvic",), agent_budgets={"mpvic": 40}, agent_kwargs={"mpvic": dict(SMALL_MPC)},
        transfer_source="vilc/CartesianCompliance-v0", transfer_agents=("mpvic",),
        transfer_env_kwargs={"force_profile": "train", "resample_period": 1.0, **ENV},
    )


def _without_timings(value):
    """A train_stats value with the agents' timings (``*_seconds``: fit_seconds, search_seconds) left out."""
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if not k.endswith("_seconds")}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def comparable(record: dict) -> dict:
    return {k: _without_timings(v) if k == "train_stats" else v for k, v in record.items() if k not in VOLATILE}


def mismatches(a, b, path="") -> list:
    """Where two records (JSON values) differ: everything exactly, floats bit for bit (NaN equals NaN)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return [f"{path}: keys {sorted(set(a) ^ set(b))}"]
        return [m for k in a for m in mismatches(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} vs {len(b)}"]
        return [m for i, (x, y) in enumerate(zip(a, b)) for m in mismatches(x, y, f"{path}[{i}]")]
    if isinstance(a, float) and isinstance(b, float):
        return [] if (a == b or (a != a and b != b)) else [f"{path}: {a!r} vs {b!r}"]
    return [] if (type(a) is type(b) and a == b) else [f"{path}: {a!r} vs {b!r}"]


def assert_same_record(record: dict, reference: dict) -> None:
    diff = mismatches(comparable(record), comparable(reference))
    assert not diff, f"{record.get('agent')} | {record.get('task')} | seed {record.get('seed')}: {diff[:5]}"


def by_key(records) -> dict:
    out = {}
    for r in records:
        key = (r["agent"], r["task"], r["seed"])
        assert key not in out, f"two records for {key}"
        out[key] = r
    return out

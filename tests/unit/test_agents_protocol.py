"""Agent protocol and baselines, on a toy env that implements the vilc env contract.

The toy env (also used by test_bench.py) is a point mass on a critically damped
spring, one spring per world axis, pushed by a force pulse along the adapted
axes. Its physics is simple enough that Hooke's law predicts the deflection, so
the tests compare agents on physics rather than on stored numbers.
"""
from __future__ import annotations

import json
from typing import Any, Dict, Optional, Sequence, Tuple

import gymnasium as gym
import numpy as np
import pytest

from vilc_tasks.agents.base import Agent, EnvBinding
from vilc_tasks.agents.baselines import (
    AdaptiveLawAgent,
    CompliantAgent,
    FixedStiffnessAgent,
    ForceScheduledAgent,
    StiffAgent,
    applicable,
    why_not_applicable,
)
from vilc_tasks.agents.registry import AGENTS, agent_class, make_agent
from vilc_tasks.errors import UnknownNameError

TOY_ID = "vilc_test/ToySpring-v0"
AXES = ("x", "y", "z")


class ToySpringEnv(gym.Env):
    """Point mass held at a goal by a diagonal spring-damper, pushed by a force pulse.

    Dynamics per axis: m a = -K x - 2 sqrt(K m) v + f, integrated with
    semi-implicit Euler at ``control_dt / substeps``. The push is a pulse of
    random magnitude in [push_min, push_max] N and random sign on each adapted
    axis, starting at a random step. Cost per step = alpha_Q (|dx| / 1 cm)^2 +
    alpha_R sum (K / K_max)^2 over adapted axes; reward = -cost.
    """

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        adapted_dofs: Sequence[str] = ("z",),
        horizon: int = 30,
        alpha_Q: float = 1.0,
        alpha_R: float = 0.1,
        mass: float = 2.0,
        k_min: float = 50.0,
        k_max: float = 2000.0,
        k_fixed: float = 1000.0,
        push_min: float = 10.0,
        push_max: float = 20.0,
        adaptive: bool = False,
        substeps: int = 10,
    ) -> None:
        self.adapted_dofs: Tuple[str, ...] = tuple(adapted_dofs)
        self._idx = np.array([AXES.index(d) for d in self.adapted_dofs])
        n = len(self.adapted_dofs)
        self.horizon, self.alpha_Q, self.alpha_R, self.mass = horizon, alpha_Q, alpha_R, mass
        self.action_low = np.full(n, k_min)
        self.action_high = np.full(n, k_max)
        self.k_fixed, self.push_min, self.push_max = k_fixed, push_min, push_max
        self.supports_adaptive_law = adaptive
        self.control_dt, self.substeps = 0.1, substeps
        self.obs_layout = {
            "eef_pos": slice(0, 3), "eef_vel": slice(3, 6), "f_ext": slice(6, 9),
            "goal_pos": slice(9, 12), "stiffness": slice(12, 12 + n),
        }
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (12 + n,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (n,), np.float32)
        self.goal = np.array([0.4, 0.0, 0.3])

    def stiffness_to_action(self, stiffness: np.ndarray) -> np.ndarray:
        k = np.asarray(stiffness, dtype=float)
        return 2.0 * (k - self.action_low) / (self.action_high - self.action_low) - 1.0

    def action_to_stiffness(self, action: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        return self.action_low + 0.5 * (a + 1.0) * (self.action_high - self.action_low)

    def adaptive_law_action(self) -> np.ndarray:
        return np.zeros(len(self.adapted_dofs), dtype=np.float32)

    def _force(self) -> np.ndarray:
        f = np.zeros(3)
        if self._push_start <= self._t < self._push_start + self._push_len:
            f[self._idx] = self._push
        return f

    def _obs(self) -> np.ndarray:
        return np.concatenate([self.goal + self._x, self._v, self._f, self.goal, self._k[self._idx]]).astype(np.float32)

    def _info(self) -> Dict[str, Any]:
        deviation = float(np.linalg.norm(self._x))
        return {"stiffness": self._k.copy(), "f_ext": self._f.copy(), "eef_pos": self.goal + self._x,
                "goal_pos": self.goal.copy(), "deviation": deviation, "max_deviation_m": self._max_dev}

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        rng = self.np_random
        self._x, self._v = np.zeros(3), np.zeros(3)
        self._k = np.full(3, self.k_fixed)
        self._k[self._idx] = self.action_low
        self._t, self._max_dev, self._dev_sum = 0, 0.0, 0.0
        self._push_start = int(rng.integers(3, 8))
        self._push_len = int(rng.integers(8, 15))
        self._push = rng.uniform(self.push_min, self.push_max, len(self._idx)) * rng.choice([-1.0, 1.0], len(self._idx))
        self._f = self._force()
        return self._obs(), self._info()

    def step(self, action: np.ndarray):
        action = np.asarray(action, dtype=float)
        if action.shape != self.action_space.shape or not np.all(np.isfinite(action)):
            raise ValueError(f"bad action {action!r}")
        self._k[self._idx] = self.action_to_stiffness(action)
        damping = 2.0 * np.sqrt(self._k * self.mass)
        h = self.control_dt / self.substeps
        for _ in range(self.substeps):
            self._f = self._force()
            acc = (-self._k * self._x - damping * self._v + self._f) / self.mass
            self._v = self._v + h * acc
            self._x = self._x + h * self._v
        self._t += 1
        self._f = self._force()
        deviation = float(np.linalg.norm(self._x))
        self._max_dev = max(self._max_dev, deviation)
        self._dev_sum += deviation
        k_adapted = self._k[self._idx]
        compliance_cost = float(np.sum((k_adapted / self.action_high) ** 2))
        cost = self.alpha_Q * (deviation / 0.01) ** 2 + self.alpha_R * compliance_cost
        return self._obs(), -cost, False, self._t >= self.horizon, self._info()

    def episode_metrics(self) -> Dict[str, float]:
        return {"max_deviation_m": self._max_dev, "mean_deviation_m": self._dev_sum / max(self._t, 1),
                "success": float(self._max_dev < 0.02)}


if TOY_ID not in gym.registry:
    gym.register(TOY_ID, entry_point=ToySpringEnv)


def make_toy(**kwargs: Any) -> gym.Env:
    return gym.make(TOY_ID, **kwargs)


def rollout(agent: Agent, env: gym.Env, seed: int) -> Tuple[np.ndarray, Dict[str, float]]:
    """Actions of one episode and the env's episode metrics."""
    obs, info = env.reset(seed=seed)
    agent.reset()
    actions, done = [], False
    while not done:
        action = agent.act(obs, info)
        actions.append(action)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    return np.array(actions), env.unwrapped.episode_metrics()


# -- registry -----------------------------------------------------------------------
def test_registry_holds_the_baselines() -> None:
    for name, cls in [("compliant", CompliantAgent), ("stiff", StiffAgent), ("fixed", FixedStiffnessAgent),
                      ("force_scheduled", ForceScheduledAgent), ("adaptive", AdaptiveLawAgent)]:
        assert AGENTS[name] is cls
        assert isinstance(make_agent(name) if name != "fixed" else make_agent(name, stiffness=300.0), cls)


def test_unknown_agent_name_lists_the_valid_ones() -> None:
    with pytest.raises(KeyError) as err:
        make_agent("stiffest")
    message = str(err.value)
    assert "stiffest" in message
    for name in ("compliant", "stiff", "force_scheduled", "adaptive"):
        assert name in message
    with pytest.raises(ValueError):
        agent_class("stiffest")
    assert isinstance(err.value, UnknownNameError)


def test_unknown_option_is_refused_naming_the_valid_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown option.*'d_alow'.*d_allow"):
        make_agent("force_scheduled", d_alow=0.02)
    with pytest.raises(ValueError, match="takes no options"):
        make_agent("adaptive", gamma=1.0)
    with pytest.raises(ValueError, match="d_allow"):
        make_agent("force_scheduled", d_allow=-0.01)
    with pytest.raises(ValueError, match="needs stiffness"):
        make_agent("fixed")


# -- behaviour ----------------------------------------------------------------------
def test_fixed_agents_hold_the_ends_of_the_range_or_a_given_value() -> None:
    env = make_toy(adapted_dofs=("x", "z"))
    base = env.unwrapped
    for agent, expected in [(make_agent("compliant"), base.action_low), (make_agent("stiff"), base.action_high),
                            (make_agent("stiff", stiffness=[300.0, 700.0]), np.array([300.0, 700.0]))]:
        assert agent.train(env, budget=1000, seed=0) == {"samples": 0}
        actions, _ = rollout(agent, env, seed=1)
        assert np.allclose(actions, actions[0])
        np.testing.assert_allclose(base.action_to_stiffness(actions[0]), expected, rtol=1e-5)
    with pytest.raises(ValueError, match="outside the task's range"):
        make_agent("compliant", stiffness=10.0).train(env, 0, 0)
    with pytest.raises(ValueError, match="3 values for 2 adapted DoFs"):
        make_agent("fixed", stiffness=[100.0, 200.0, 300.0]).train(env, 0, 0)


def test_act_before_train_and_wrong_obs_shape_are_refused() -> None:
    agent = make_agent("stiff")
    with pytest.raises(RuntimeError, match="train"):
        agent.act(np.zeros(13, dtype=np.float32))
    env = make_toy()
    agent.train(env, 0, 0)
    with pytest.raises(ValueError, match=r"shape \(13,\)"):
        agent.act(np.zeros(14, dtype=np.float32))


def test_stiff_agent_deviates_less_than_compliant_one() -> None:
    """Under the same pushes a stiffer spring deflects less (Hooke: dx = f / K)."""
    env = make_toy(adapted_dofs=("x", "y", "z"))
    deviations = {}
    for name in ("compliant", "stiff", "force_scheduled"):
        agent = make_agent(name)
        agent.train(env, 0, 0)
        deviations[name] = np.mean([rollout(agent, env, seed=s)[1]["max_deviation_m"] for s in range(3)])
    assert deviations["stiff"] < deviations["force_scheduled"] < deviations["compliant"]
    # Hooke's law bounds: a compliant spring lets a >= 10 N push move it much more than 10 N / K_max.
    assert deviations["compliant"] > 10.0 * deviations["stiff"]


def test_force_scheduled_stiffness_follows_the_push() -> None:
    env = make_toy(adapted_dofs=("z",))
    agent = make_agent("force_scheduled", d_allow=0.02)
    agent.train(env, 0, 0)
    base = env.unwrapped
    for f_z, expected in [(0.0, 50.0), (10.0, 500.0), (-10.0, 500.0), (1000.0, 2000.0)]:
        obs = np.zeros(13, dtype=np.float32)
        obs[base.obs_layout["f_ext"]] = [5.0, -3.0, f_z]  # off-axis forces must not matter
        assert base.action_to_stiffness(agent.act(obs))[0] == pytest.approx(expected, rel=1e-5)


def test_force_scheduled_stiffens_only_while_pushed() -> None:
    env = make_toy(adapted_dofs=("z",))
    agent = make_agent("force_scheduled")
    agent.train(env, 0, 0)
    obs, info = env.reset(seed=3)
    pushed, rest = [], []
    for _ in range(30):
        action = agent.act(obs, info)
        (pushed if np.abs(obs[6:9]).max() > 0 else rest).append(env.unwrapped.action_to_stiffness(action)[0])
        obs, _, _, truncated, info = env.step(action)
    assert pushed and rest
    assert min(pushed) > 10 * max(rest)


def test_adaptive_agent_applies_only_where_the_controller_has_a_law() -> None:
    plain, adaptive = make_toy(), make_toy(adaptive=True)
    assert not applicable("adaptive", plain)
    assert applicable("adaptive", adaptive)
    assert applicable("compliant", plain) and applicable("force_scheduled", plain)
    with pytest.raises(ValueError, match="no adaptive law"):
        make_agent("adaptive").train(plain, 0, 0)
    agent = make_agent("adaptive")
    assert agent.train(adaptive, 100, 0) == {"samples": 0}
    actions, _ = rollout(agent, adaptive, seed=0)
    np.testing.assert_array_equal(actions, np.broadcast_to(adaptive.unwrapped.adaptive_law_action(), actions.shape))


# -- save / load --------------------------------------------------------------------
@pytest.mark.parametrize("name,options,dofs", [
    ("compliant", {}, ("z",)),
    ("stiff", {"stiffness": 1234.5}, ("x", "y")),
    ("fixed", {"stiffness": [100.0, 900.0, 1500.0]}, ("x", "y", "z")),
    ("force_scheduled", {"d_allow": 0.005}, ("x", "z")),
])
def test_save_load_round_trip_reproduces_actions(tmp_path, name: str, options: Dict[str, Any], dofs) -> None:
    env = make_toy(adapted_dofs=dofs)
    agent = make_agent(name, **options)
    agent.train(env, 0, 0)
    path = tmp_path / "agent.vilc"
    agent.save(path)
    assert path.exists()  # saved under the caller's name, no ".npz" appended
    loaded = Agent.load(path, env=env)
    assert type(loaded) is type(agent) and loaded.config == agent.config
    original, _ = rollout(agent, env, seed=5)
    again, _ = rollout(loaded, env, seed=5)
    np.testing.assert_array_equal(original, again)
    assert type(agent).load(path) is not None


def test_adaptive_agent_round_trip(tmp_path) -> None:
    env = make_toy(adaptive=True)
    agent = make_agent("adaptive")
    agent.train(env, 0, 0)
    agent.save(tmp_path / "a.npz")
    loaded = AdaptiveLawAgent.load(tmp_path / "a.npz")
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(loaded.act(obs), agent.act(obs))


def test_saved_file_records_class_version_and_dimensions(tmp_path) -> None:
    env = make_toy(adapted_dofs=("x", "y"))
    agent = make_agent("stiff")
    agent.train(env, 0, 0)
    agent.save(tmp_path / "a.npz")
    with np.load(tmp_path / "a.npz", allow_pickle=False) as data:
        meta = json.loads(str(data["__meta__"]))
    assert meta["agent"] == "stiff" and meta["class"].endswith("StiffAgent")
    assert meta["version"] == StiffAgent.version
    assert meta["binding"]["obs_dim"] == 14 and meta["binding"]["action_dim"] == 2
    assert meta["binding"]["adapted_dofs"] == ["x", "y"] and meta["binding"]["task_id"] == TOY_ID


def test_corrupt_files_are_refused_clearly(tmp_path) -> None:
    env = make_toy()
    agent = make_agent("stiff")
    agent.train(env, 0, 0)
    good = tmp_path / "good.npz"
    agent.save(good)
    data = good.read_bytes()

    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not an agent at all")
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(data[: len(data) // 2])
    flipped = tmp_path / "flipped.npz"
    raw = bytearray(data)
    raw[len(raw) // 3] ^= 0xFF
    flipped.write_bytes(bytes(raw))
    for path in (garbage, truncated, flipped):
        with pytest.raises(ValueError, match=r"corrupt|not a|format|stiffness|config|binding"):
            Agent.load(path)

    foreign = tmp_path / "foreign.npz"
    with open(foreign, "wb") as fh:
        np.savez(fh, weights=np.zeros(3))
    with pytest.raises(ValueError, match="__meta__"):
        Agent.load(foreign)
    with pytest.raises(FileNotFoundError):
        Agent.load(tmp_path / "missing.npz")


def _rewrite(path, meta_change=None, arrays=None) -> None:
    """Rewrite a saved agent file with edited metadata / arrays (what a bad file looks like)."""
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["__meta__"]))
        stored = {k: data[k] for k in data.files if k != "__meta__"}
    if meta_change:
        meta_change(meta)
    with open(path, "wb") as fh:
        np.savez(fh, __meta__=np.array(json.dumps(meta)), **(arrays if arrays is not None else stored))


def test_file_for_other_dimensions_is_refused(tmp_path) -> None:
    one_axis, two_axes = make_toy(adapted_dofs=("z",)), make_toy(adapted_dofs=("x", "z"))
    agent = make_agent("stiff")
    agent.train(one_axis, 0, 0)
    path = tmp_path / "a.npz"
    agent.save(path)
    with pytest.raises(ValueError, match=r"other dimensions.*obs_dim 13 vs 14.*action_dim 1 vs 2"):
        Agent.load(path, env=two_axes)
    with pytest.raises(ValueError, match="stiffness range"):
        Agent.load(path, env=make_toy(adapted_dofs=("z",), k_max=3000.0))

    _rewrite(path, arrays={"stiffness": np.array([2000.0, 2000.0])})
    with pytest.raises(ValueError, match=r"'stiffness' has shape \(2,\), expected \(1,\)"):
        Agent.load(path)


def test_foreign_class_version_or_options_are_refused(tmp_path) -> None:
    env = make_toy()
    agent = make_agent("stiff")
    agent.train(env, 0, 0)
    path = tmp_path / "a.npz"
    agent.save(path)
    with pytest.raises(ValueError, match="holds a StiffAgent.*not a ForceScheduledAgent"):
        ForceScheduledAgent.load(path)
    assert isinstance(FixedStiffnessAgent.load(path), StiffAgent)  # a subclass is fine

    _rewrite(path, lambda m: m.update(version=99))
    with pytest.raises(ValueError, match="version 99"):
        Agent.load(path)
    _rewrite(path, lambda m: m.update(version=1, config={"stifness": 3.0}))
    with pytest.raises(ValueError, match="unknown option"):
        Agent.load(path)
    _rewrite(path, lambda m: m.update(config={}, agent="sac9000"))
    with pytest.raises(ValueError, match="unknown agent 'sac9000'"):
        Agent.load(path)


def test_translational_agents_refuse_other_dofs_and_name_them() -> None:
    env = make_toy(adapted_dofs=("x", "z"))
    env.unwrapped.adapted_dofs = ("x", "rz")
    binding = EnvBinding.from_env(env)
    assert binding.non_translational_dofs() == ("rz",)
    with pytest.raises(ValueError, match=r"\['rz'\] are not translational"):
        binding.axis_indices()
    assert why_not_applicable("force_scheduled", env) == (
        "it schedules translational stiffness only, but the task adapts ['rz']"
    )
    assert applicable("compliant", env)


def test_binding_reads_the_contract_and_refuses_a_nonlinear_map() -> None:
    env = make_toy(adapted_dofs=("y", "z"))
    binding = EnvBinding.from_env(env)
    assert binding.adapted_dofs == ("y", "z") and binding.axis_indices() == (1, 2)
    assert binding.obs_layout["f_ext"] == (6, 9) and binding.control_dt == pytest.approx(0.1)
    k = np.array([123.0, 1777.0])
    np.testing.assert_allclose(binding.stiffness_to_action(k), env.unwrapped.stiffness_to_action(k), atol=1e-6)
    assert EnvBinding.from_dict(binding.to_dict()) == binding

    env.unwrapped.stiffness_to_action = lambda K: np.log(np.asarray(K)) / 10.0
    with pytest.raises(ValueError, match="not the linear"):
        EnvBinding.from_env(env)

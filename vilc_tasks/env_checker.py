"""Check that an env follows the vilc env contract, as stable-baselines3's ``check_env`` does for gymnasium's.

:func:`check_env` runs small ``_check_*`` helpers over what agents and the leaderboard read
from a task (see :mod:`vilc_tasks.contract`):

- the spaces: a 1-D float observation Box, a 1-D action Box on [-1, 1];
- the contract attributes: ``obs_layout`` (contiguous, disjoint slices inside the observation,
  the parts the agents read), ``adapted_dofs``, ``action_kind``, ``action_map``,
  ``f_ext_timing``, the bounds ``action_low`` / ``action_high``;
- the action map: ``stiffness_to_action`` sends the bounds to -1 / +1 and their (arithmetic
  or geometric) mean to 0, and ``action_to_stiffness`` inverts it;
- a short rollout: finite observations inside the observation space, the commanded stiffness
  (or gains) observed, ``reward_fn`` (pure, batched, numpy and torch) equal to ``step``'s reward;
- determinism: the same reset seed and actions give the same trajectory, bit for bit;
- the ``f_ext`` convention: the force an env reports is the one the environment applies to the
  end effector (N, world frame), so a compliant arm gives way along it.

What is broken raises :class:`ContractError`; what may work badly warns
(:class:`ContractWarning`). Each message names the fix. A third-party task runs it as::

    from vilc_tasks import check_env
    check_env(MyTask())
"""
from __future__ import annotations

import warnings
from typing import Any, Dict, List, Sequence, Tuple

import gymnasium as gym
import numpy as np

from vilc_tasks.specs.base import ACTION_KINDS, ACTION_MAPS, F_EXT_TIMINGS

#: the observation parts every agent of the package reads on a stiffness task
STIFFNESS_PARTS: Tuple[str, ...] = ("eef_pos", "eef_vel", "f_ext", "goal_pos", "stiffness")
#: ... and on a force-tracking task (``action_kind == "force_gains"``)
FORCE_GAIN_PARTS: Tuple[str, ...] = ("eef_pos", "eef_vel", "f_ext", "goal_pos", "f_desired", "force_gains")
#: the contract's attributes and methods
CONTRACT_ATTRIBUTES: Tuple[str, ...] = (
    "obs_layout", "adapted_dofs", "action_kind", "action_map", "f_ext_timing", "action_low", "action_high",
    "stiffness_to_action", "action_to_stiffness", "reward_fn",
)
#: relative and absolute tolerance of ``reward_fn`` against ``step``'s reward (the
#: observation is float32, the env may score its float64 state)
REWARD_RTOL, REWARD_ATOL = 1e-4, 1e-5


class ContractError(ValueError):
    """The env breaks the vilc env contract; the message says what and how to fix it."""


class ContractWarning(UserWarning):
    """The env follows the contract but may work badly with the package's agents."""


def check_env(env: gym.Env, steps: int = 20, seed: int = 0, warn: bool = True) -> None:
    """Check ``env`` against the vilc env contract.

    Args:
        env: a gymnasium env (wrapped or not) that claims the vilc contract; it is reset and
            stepped (``steps`` steps, a few times), not closed.
        steps: length of each rollout (policy steps); at least 2.
        seed: reset seed of the rollouts.
        warn: emit :class:`ContractWarning` for what may work badly (off: errors only).

    Raises:
        ContractError: naming the first broken part of the contract and its fix.
        ValueError: ``steps`` under 2.
    """
    if not (isinstance(steps, int) and steps >= 2):
        raise ValueError(f"steps must be an int of at least 2, got {steps!r}")
    base = env.unwrapped
    _check_spaces(env)
    _check_attributes(base)
    layout = _check_layout(env, base, warn)
    _check_action_map(base)
    actions = _actions(env, steps, seed)
    first = _rollout(env, seed, actions)
    _check_determinism(first, _rollout(env, seed, actions))
    _check_rollout(env, base, layout, first)
    _check_reward_fn(base, first)
    if warn:
        _check_f_ext(base, layout, _rollout(env, seed, [_lowest(base)] * steps))


# -- the helpers ---------------------------------------------------------------------------
def _fail(what: str, fix: str) -> None:
    raise ContractError(f"{what}: {fix}")


def _warn(what: str, fix: str) -> None:
    warnings.warn(f"{what}: {fix}", ContractWarning, stacklevel=3)


def _check_spaces(env: gym.Env) -> None:
    obs, act = env.observation_space, env.action_space
    if not (isinstance(obs, gym.spaces.Box) and len(obs.shape) == 1):
        _fail(f"the observation space is {obs}", "the contract needs a flat gymnasium.spaces.Box of shape (n,)")
    if not np.issubdtype(obs.dtype, np.floating):
        _fail(f"the observation space has dtype {obs.dtype}", "observations are float32 vectors")
    if not (isinstance(act, gym.spaces.Box) and len(act.shape) == 1 and act.shape[0] > 0):
        _fail(f"the action space is {act}", "the contract needs a Box of shape (n_adapted,)")
    if not (np.all(act.low == -1.0) and np.all(act.high == 1.0)):
        _fail(f"the action space spans [{act.low.tolist()}, {act.high.tolist()}]",
              "actions are normalised to [-1, 1]; map them onto [action_low, action_high] with action_to_stiffness")


def _check_attributes(base: Any) -> None:
    missing = [name for name in CONTRACT_ATTRIBUTES if not hasattr(base, name)]
    if missing:
        _fail(f"{type(base).__name__} lacks {missing}",
              "derive the env from vilc_tasks.contract.SpecEnvContract and set task_spec, weights, action_low and "
              "action_high, or define them (see vilc_tasks.contract)")
    for name, valid in (("action_kind", ACTION_KINDS), ("action_map", ACTION_MAPS), ("f_ext_timing", F_EXT_TIMINGS)):
        if getattr(base, name) not in valid:
            _fail(f"{name} is {getattr(base, name)!r}", f"valid ones are {list(valid)}")
    n = base.unwrapped.action_space.shape[0] if hasattr(base, "action_space") else None
    dofs = tuple(base.adapted_dofs)
    if len(dofs) != n:
        _fail(f"adapted_dofs {dofs} has {len(dofs)} names for an action of {n} entries", "name each action entry once")
    low, high = (np.asarray(getattr(base, k), dtype=float) for k in ("action_low", "action_high"))
    if low.shape != (n,) or high.shape != (n,):
        _fail(f"action_low / action_high have shapes {low.shape} / {high.shape}",
              f"give one value per action entry: ({n},)")
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(0.0 <= low) and np.all(low < high)):
        _fail(f"the action bounds are low={low.tolist()}, high={high.tolist()}",
              "they must satisfy 0 <= low < high < inf")
    if base.action_map == "log" and not np.all(low > 0):
        _fail(f"a log action map with low={low.tolist()}", "a log map needs positive lower bounds")


def _check_layout(env: gym.Env, base: Any, warn: bool) -> Dict[str, slice]:
    dim = env.observation_space.shape[0]
    layout: Dict[str, slice] = {}
    covered = np.zeros(dim, dtype=int)
    for name, part in base.obs_layout.items():
        if not isinstance(part, slice):
            _fail(f"obs_layout[{name!r}] is {part!r}", "each part is a slice of the flat observation")
        start, stop, step = part.indices(dim)
        if step != 1 or not 0 <= start < stop <= dim or (part.stop is not None and part.stop > dim):
            _fail(f"obs_layout[{name!r}] = {part} in an observation of {dim}",
                  "each part is a contiguous, non-empty slice inside the observation")
        covered[start:stop] += 1
        layout[str(name)] = slice(start, stop)
    if np.any(covered > 1):
        _fail(f"obs_layout parts overlap at indices {np.flatnonzero(covered > 1).tolist()}", "give each entry one part")
    required = STIFFNESS_PARTS if base.action_kind == "stiffness" else FORCE_GAIN_PARTS
    missing = [name for name in required if name not in layout]
    if missing:
        _fail(f"obs_layout has no {missing}", f"a {base.action_kind} task's observation has the parts {list(required)}")
    for name in ("eef_pos", "eef_vel", "f_ext", "goal_pos"):
        if layout[name].stop - layout[name].start != 3:
            _fail(f"obs_layout[{name!r}] has {layout[name].stop - layout[name].start} entries",
                  "it is a 3-vector (world frame)")
    action_part = required[-1]
    if layout[action_part].stop - layout[action_part].start != env.action_space.shape[0]:
        _fail(f"obs_layout[{action_part!r}] has {layout[action_part].stop - layout[action_part].start} entries",
              f"it observes the {env.action_space.shape[0]} commanded values of adapted_dofs")
    if warn and np.any(covered == 0):
        _warn(f"observation entries {np.flatnonzero(covered == 0).tolist()} belong to no obs_layout part",
              "name them in obs_layout, or model-based agents cannot tell what they are")
    return layout


def _check_action_map(base: Any) -> None:
    low, high = (np.asarray(getattr(base, k), dtype=float) for k in ("action_low", "action_high"))
    mid = np.sqrt(low * high) if base.action_map == "log" else 0.5 * (low + high)
    for values, a in ((low, -1.0), (high, 1.0), (mid, 0.0)):
        got = np.asarray(base.stiffness_to_action(values), dtype=float)
        if got.shape != values.shape or not np.allclose(got, a, atol=1e-5):
            _fail(f"stiffness_to_action({values.tolist()}) = {got.tolist()}, expected {a}",
                  f"it is the {base.action_map} map of [-1, 1] onto [action_low, action_high] (action_map)")
    a = np.linspace(-1.0, 1.0, 5)[:, None] * np.ones(low.shape)
    back = np.asarray(base.stiffness_to_action(np.asarray(base.action_to_stiffness(a), dtype=float)), dtype=float)
    if not np.allclose(back, a, atol=1e-5):
        _fail("stiffness_to_action(action_to_stiffness(a)) differs from a",
              "action_to_stiffness is the inverse of stiffness_to_action, batched over leading axes")


def _actions(env: gym.Env, steps: int, seed: int) -> List[np.ndarray]:
    rng = np.random.default_rng(seed)
    n = env.action_space.shape[0]
    return [rng.uniform(-1.0, 1.0, n).astype(np.float32) for _ in range(steps)]


def _lowest(base: Any) -> np.ndarray:
    return -np.ones(len(base.adapted_dofs), dtype=np.float32)


Rollout = Dict[str, np.ndarray]


def _rollout(env: gym.Env, seed: int, actions: Sequence[np.ndarray]) -> Rollout:
    """Observations (T + 1, n), the actions taken (T, m) and rewards (T,) of one episode from
    ``seed`` (shorter where it ended)."""
    obs, _ = env.reset(seed=seed)
    observations, taken, rewards = [np.array(obs, dtype=np.float64, copy=True)], [], []
    for a in actions:
        obs, r, terminated, truncated, _ = env.step(a)
        observations.append(np.array(obs, dtype=np.float64, copy=True))
        taken.append(np.asarray(a, dtype=np.float64))
        rewards.append(float(r))
        if terminated or truncated:
            break
    return {"obs": np.stack(observations), "actions": np.stack(taken), "rewards": np.asarray(rewards)}


def _check_rollout(env: gym.Env, base: Any, layout: Dict[str, slice], run: Rollout) -> None:
    obs = run["obs"]
    if not np.all(np.isfinite(obs)):
        step = int(np.flatnonzero(~np.all(np.isfinite(obs), axis=1))[0])
        _fail(f"the observation after {step} steps is not finite", "check the simulator state and the force reading")
    if not np.all(np.isfinite(run["rewards"])):
        _fail("a reward is not finite", "the cost terms must stay finite for actions in [-1, 1]")
    space = env.observation_space
    for t, o in enumerate(obs):
        if not space.contains(o.astype(space.dtype)):
            _fail(f"the observation after {t} steps lies outside observation_space",
                  "widen the space's bounds (np.inf where a quantity is unbounded)")
    name = "stiffness" if base.action_kind == "stiffness" else "force_gains"
    part = layout[name]
    commanded = np.asarray(base.action_to_stiffness(run["actions"]), dtype=float)
    before, after = obs[:-1, part], obs[1:, part]
    applied = np.all(np.isclose(after, commanded, rtol=1e-4, atol=1e-6), axis=1)
    held = np.all(np.isclose(after, before, rtol=1e-4, atol=1e-6), axis=1)  # e.g. gains set once per episode
    if not np.all(applied | held) or not applied[0]:
        t = int(np.flatnonzero(~(applied | held))[0]) if not np.all(applied | held) else 0
        _fail(f"after step {t} the observation's {name!r} part is {after[t].tolist()}, the action commanded "
              f"{commanded[t].tolist()}",
              "observe the stiffness (or gains) in effect: those the last action set, as action_to_stiffness maps "
              "them, or those held from before")


def _check_reward_fn(base: Any, run: Rollout) -> None:
    o, a, o2, r = run["obs"][:-1], run["actions"], run["obs"][1:], run["rewards"]
    batched = np.asarray(base.reward_fn(o, a, o2), dtype=float)
    if batched.shape != r.shape:
        _fail(f"reward_fn on a batch of {len(r)} transitions returns shape {batched.shape}",
              "reward_fn(obs, action, next_obs) is batched over leading axes and returns one reward per transition")
    single = np.array([float(np.asarray(base.reward_fn(o[t], a[t], o2[t]))) for t in range(len(r))])
    for name, got in (("batched", batched), ("one transition at a time", single)):
        if not np.allclose(got, r, rtol=REWARD_RTOL, atol=REWARD_ATOL):
            t = int(np.argmax(np.abs(got - r)))
            _fail(f"reward_fn ({name}) gives {got[t]:.6g} at step {t}, step() gave {r[t]:.6g}",
                  "reward_fn scores (obs, action, next_obs) exactly as step() does, from the observation alone")
    try:
        import torch
    except ImportError:  # the planners' torch path is checked where torch is installed
        return
    as_torch = base.reward_fn(*(torch.as_tensor(x, dtype=torch.float64) for x in (o, a, o2)))
    if not (torch.is_tensor(as_torch)
            and np.allclose(as_torch.detach().numpy(), r, rtol=REWARD_RTOL, atol=REWARD_ATOL)):
        _fail("reward_fn on torch tensors does not give step()'s rewards as a tensor",
              "write it with array-API operations that work on numpy arrays and torch tensors alike")


def _check_determinism(first: Rollout, second: Rollout) -> None:
    for key in ("obs", "rewards"):
        if first[key].shape != second[key].shape or not np.array_equal(first[key], second[key]):
            _fail(f"two episodes from the same reset seed and actions differ in their {key}",
                  "draw every random quantity from a generator seeded in reset(seed=...), never from global state")


def _check_f_ext(base: Any, layout: Dict[str, slice], run: Rollout) -> None:
    """At the lowest stiffness the arm gives way along the force that acted during each step."""
    obs = run["obs"]
    acted = obs[1:, layout["f_ext"]] if base.f_ext_timing == "ended" else obs[:-1, layout["f_ext"]]
    deviation = obs[1:, layout["eef_pos"]] - obs[1:, layout["goal_pos"]]
    strong = np.linalg.norm(acted, axis=1) > 1.0
    if not np.any(strong):
        _warn("no step of the rollout sensed over 1 N",
              "the f_ext sign convention could not be checked on this episode")
        return
    alignment = float(np.sum(acted[strong] * deviation[strong]))
    if alignment < 0:
        _warn("at the lowest stiffness the arm moves against the sensed f_ext",
              "f_ext is the force the environment applies to the end effector (N, world frame): "
              "negate a sensor's reading of the force the arm applies")

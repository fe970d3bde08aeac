"""Soft Actor-Critic (stable-baselines3) as a stiffness agent: the model-free baseline of ch. 11.

SAC learns a squashed-Gaussian policy from the task reward alone; the thesis
trained it for 500 000 env steps per task. ``train`` runs stable-baselines3's
:class:`~stable_baselines3.SAC` on the env for the sample budget, evaluating the
deterministic policy every ``eval_freq`` steps on a second env made from the
same gymnasium spec. ``act`` is the deterministic policy: the squashed mean
tanh(mu(obs)) mapped to the env's action bounds, which on a vilc env is the
normalised stiffness action in [-1, 1]^n.

Save / load stores the actor's weights (float32), the action bounds and, for
fine-tuning, the critics' weights and the entropy coefficient as plain arrays,
so a loaded agent acts exactly like the trained one; the replay buffer's
transitions only with ``save_data=True`` (files without critics, from earlier
versions, still load and act).

Fine-tuning: ``train`` on an agent that already holds a policy (loaded with
:meth:`SACAgent.load`, or trained before) continues from its actor, critics and
entropy coefficient on the env it is given, which must have the same spaces and
contract (e.g. another task seen through :class:`vilc_tasks.wrappers.CommonStiffness`);
``SACConfig(init_from=path)`` starts a new agent from a saved file the same way. The
replay buffer starts empty (or with the saved transitions, see ``save_data``), and
during the ``learning_starts`` warm-up the actions
come from the loaded (stochastic) policy instead of uniform noise, so the warm-up
does not throw away what was learnt::

    agent = SACAgent.load("sac_compliance.npz")
    agent.train(CommonStiffness(gym.make("vilc/Push-v0")), budget=20_000, seed=0)

Beyond the vilc tasks, the agent trains on any gymnasium env with a 1-D Box
observation and a 1-D Box action space (e.g. ``Pendulum-v1``). Such a plain
env has no stiffness map, so its binding carries placeholder stiffness bounds
[0, 1] and DoF names ``action0, action1, ...``; its actions are in the env's own
units, bounds saved with the agent.
"""
from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import os
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple, Type

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import TensorBoardOutputFormat
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv
from stable_baselines3.sac.policies import Actor
from tqdm.auto import tqdm

from vilc_tasks.agents.base import A, Agent, EnvBinding, PathLike
from vilc_tasks.agents.binding import env_name
from vilc_tasks.agents.training_log import EPISODE_RETURN, check_log_folder

__all__ = ["SACAgent", "SACConfig"]

# Attributes of the vilc env contract; an env with none of them is a plain control problem.
_CONTRACT_ATTRS = ("obs_layout", "adapted_dofs", "action_low", "action_high",
                   "stiffness_to_action", "action_to_stiffness")
_ACTOR_PREFIX = "actor."
_CRITIC_PREFIX = "critic."
_ENT_KEY = "log_ent_coef"
_DATA_PREFIX = "data."
_N_CRITICS = 2  # SB3 SAC's default pair of Q networks
# Offset between the training env's seed and the evaluation env's, so the two draw different episodes.
_EVAL_SEED_OFFSET = 1


@dataclass
class SACConfig:
    """Options of :class:`SACAgent` (stable-baselines3 SAC hyperparameters and training extras).

    Attributes:
        learning_rate: Adam step size of actor, critics and entropy coefficient.
        buffer_size: replay buffer capacity (transitions); capped at the budget.
        batch_size: transitions per gradient step.
        learning_starts: env steps of uniformly random actions before learning starts.
        gamma: discount factor per env step, in (0, 1].
        tau: Polyak coefficient of the target critics, in (0, 1].
        net_arch: hidden layer widths of the actor and of each critic.
        train_freq: env steps between training phases.
        gradient_steps: gradient steps per training phase.
        eval_freq: env steps between evaluations of the deterministic policy; 0 = none.
        n_eval_episodes: episodes per evaluation.
        tensorboard_log: folder for TensorBoard event files (needs the ``tensorboard``
            package): stable-baselines3's own (losses, entropy coefficient, ...) in its run
            folder ``sac_<i>`` below it, with ``train/episode_return`` (the return of every
            finished training episode, at the env steps so far) added; ``None`` = no
            TensorBoard logging. It changes no result.
        progress_bar: show a tqdm progress bar over the budget while training.
        device: torch device of the networks ("cpu", "cuda", "cuda:0", ...).
        torch_threads: torch intra-op threads while training, fixed so that a seed
            reproduces its training result. One is the fastest setting whenever other
            processes share the cores (on 2 loaded cores, 2 threads were about 3x slower).
        checkpoint: folder of a training checkpoint (model, replay buffer, evaluations so far),
            written every ``checkpoint_freq`` env steps; a ``train`` with the same budget, seed
            and task resumes from it (the interrupted episode restarts, so the result is not
            bit-identical to an uninterrupted run). None: no checkpoint.
        checkpoint_freq: env steps between checkpoints.
        init_from: path of a saved SAC agent file (:meth:`SACAgent.save`) to start training
            from (fine-tuning; see the module docstring); its binding must match the env's.
            None: train from scratch, or from the agent's own policy if it holds one.
        save_data: also keep the replay buffer's transitions after training and write them to
            the agent file; training that starts from such an agent or file first refills its
            replay buffer with them (the newest ``buffer_size`` of them), so fine-tuning in
            chunks learns from all its data, as one run would.
        n_envs: env processes collecting transitions (stable-baselines3's ``SubprocVecEnv``),
            each a copy made from the env's gymnasium spec, seeded ``seed + i``; 1 (default)
            steps the env given, in this process. With n > 1 a training phase runs
            ``n x gradient_steps`` gradient steps, so every transition still gets
            ``gradient_steps`` of them, and the budget, ``eval_freq`` and ``checkpoint_freq``
            must be multiples of n. The transitions come in another order than with one env,
            so a seed's result differs from its one-env result (it is reproducible at the same
            n). The gradient steps stay in this process: the gain is the env's share of the time.
    """

    learning_rate: float = 3e-4
    buffer_size: int = 1_000_000
    batch_size: int = 256
    learning_starts: int = 100
    gamma: float = 0.99
    tau: float = 0.005
    net_arch: Sequence[int] = (256, 256)
    train_freq: int = 1
    gradient_steps: int = 1
    eval_freq: int = 5_000
    n_eval_episodes: int = 5
    tensorboard_log: Optional[str] = None
    progress_bar: bool = False
    device: str = "cpu"
    torch_threads: int = 1
    checkpoint: Optional[str] = None
    checkpoint_freq: int = 10_000
    init_from: Optional[str] = None
    save_data: bool = False
    n_envs: int = 1

    def __post_init__(self) -> None:
        for name, minimum in (("buffer_size", 1), ("batch_size", 1), ("learning_starts", 0), ("train_freq", 1),
                              ("gradient_steps", 1), ("eval_freq", 0), ("n_eval_episodes", 1),
                              ("torch_threads", 1), ("checkpoint_freq", 1), ("n_envs", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
                raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
            setattr(self, name, int(value))
        for name in ("eval_freq", "checkpoint_freq"):
            if getattr(self, name) % self.n_envs:
                raise ValueError(f"{name} ({getattr(self, name)}) must be a multiple of n_envs ({self.n_envs}): "
                                 "the env processes step together")
        for name, low_open, high in (("learning_rate", 0.0, math.inf), ("gamma", 0.0, 1.0), ("tau", 0.0, 1.0)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and low_open < value <= high):
                raise ValueError(f"{name} must be a finite number in ({low_open}, {high}], got {value!r}")
            setattr(self, name, float(value))
        widths = tuple(self.net_arch) if isinstance(self.net_arch, (list, tuple)) else ()
        if not widths or not all(isinstance(w, (int, np.integer)) and not isinstance(w, bool) and w > 0
                                 for w in widths):
            raise ValueError(f"net_arch must be a non-empty sequence of positive layer widths, got {self.net_arch!r}")
        self.net_arch = tuple(int(w) for w in widths)
        if not isinstance(self.progress_bar, bool):
            raise ValueError(f"progress_bar must be True or False, got {self.progress_bar!r}")
        if self.init_from is not None and not isinstance(self.init_from, (str, os.PathLike)):
            raise ValueError(f"init_from must be the path of a saved SAC agent file or None, got {self.init_from!r}")
        if self.init_from is not None:
            self.init_from = os.fspath(self.init_from)
        self.tensorboard_log = check_log_folder(self.tensorboard_log)
        try:
            torch.device(self.device)
        except (RuntimeError, TypeError):
            raise ValueError(f"device must be a torch device such as 'cpu' or 'cuda:0', got {self.device!r}") from None


def _binding_of(env: gym.Env) -> EnvBinding:
    """The vilc binding of ``env``, or for a plain control problem one built from its spaces.

    Raises:
        ValueError: if the env implements part of the vilc contract, or its spaces are
            not 1-D Boxes with finite action bounds.
    """
    base = env.unwrapped
    if any(hasattr(base, attr) for attr in _CONTRACT_ATTRS):
        return EnvBinding.from_env(env)
    obs_space, act_space = env.observation_space, env.action_space
    if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
        raise ValueError(f"observation space must be a 1-D Box, got {obs_space}")
    _action_bounds(act_space)
    n = int(act_space.shape[0])
    spec = getattr(env, "spec", None)
    return EnvBinding(
        obs_dim=int(obs_space.shape[0]),
        action_dim=n,
        adapted_dofs=tuple(f"action{i}" for i in range(n)),
        action_low=(0.0,) * n,
        action_high=(1.0,) * n,
        obs_layout={},
        # Informative only: MuJoCo and classic-control envs expose their step as ``dt``.
        control_dt=float(getattr(base, "dt", 1.0)),
        task_id=spec.id if spec is not None else None,
    )


def _action_bounds(space: gym.Space) -> Tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 bounds of a 1-D Box action space with finite, ordered bounds."""
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        raise ValueError(f"SAC needs a 1-D Box action space, got {space}")
    return _checked_bounds(space.low, space.high)


def _checked_bounds(low: np.ndarray, high: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` as float32 arrays, refused unless finite with low < high everywhere."""
    low, high = np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32)
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(low < high)):
        raise ValueError(f"SAC needs finite action bounds with low < high, got low={low}, high={high}")
    return low, high


@contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    """Run with ``n`` torch intra-op threads, restoring the previous count afterwards."""
    previous = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


class _Evaluator(BaseCallback):
    """Every ``every`` env steps, the returns of ``episodes`` deterministic episodes on a separate env."""

    def __init__(self, env: DummyVecEnv, every: int, episodes: int) -> None:
        super().__init__()
        self._env, self._every, self._episodes = env, every, episodes
        self.records: List[Dict[str, float]] = []

    def _on_step(self) -> bool:
        if self.num_timesteps % self._every == 0:
            returns, _ = evaluate_policy(self.model, self._env, n_eval_episodes=self._episodes,
                                         deterministic=True, return_episode_rewards=True, warn=False)
            self.records.append({"samples": int(self.num_timesteps), "mean_return": float(np.mean(returns)),
                                 "std_return": float(np.std(returns))})
        return True


_CKPT_META, _CKPT_MODEL, _CKPT_BUFFER = "meta.json", "model.zip", "replay_buffer.pkl"


class _Checkpointer(BaseCallback):
    """Every ``every`` env steps: the model, the replay buffer, then the run's metadata (last, so a
    folder with metadata is complete) into ``folder``."""

    def __init__(self, folder: Path, every: int, run: Dict[str, Any], evaluator: Optional[_Evaluator]) -> None:
        super().__init__()
        self._folder, self._every, self._run, self._evaluator = folder, every, run, evaluator

    def _on_step(self) -> bool:
        if self.num_timesteps % self._every == 0:
            self._folder.mkdir(parents=True, exist_ok=True)
            self.model.save(self._folder / _CKPT_MODEL)
            self.model.save_replay_buffer(self._folder / _CKPT_BUFFER)
            meta = {**self._run, "samples": int(self.num_timesteps),
                    "eval": [] if self._evaluator is None else self._evaluator.records}
            tmp = self._folder / (_CKPT_META + ".tmp")
            tmp.write_text(json.dumps(meta))
            os.replace(tmp, self._folder / _CKPT_META)
        return True


def _read_sac_checkpoint(folder: Path, run: Dict[str, Any]) -> Optional[Dict[str, Any]]:
    """The metadata of a complete checkpoint in ``folder`` (None if there is none); refuses one of
    another run or a damaged one with a clear error."""
    meta_path = folder / _CKPT_META
    if not meta_path.exists():
        return None
    try:
        meta = json.loads(meta_path.read_text())
    except ValueError as e:
        raise ValueError(f"{meta_path} is not a readable SAC checkpoint ({e}); "
                         "delete the folder to start over") from None
    wrong = {k: (meta.get(k), v) for k, v in run.items() if meta.get(k) != v}
    if wrong:
        raise ValueError(f"checkpoint {folder} belongs to another run: {wrong} (found, expected); "
                         "delete it or pass another checkpoint folder")
    for name in (_CKPT_MODEL, _CKPT_BUFFER):
        if not (folder / name).exists():
            raise ValueError(f"checkpoint {folder} lacks {name}; delete the folder to start over")
    return meta


def _load_policy(model: SAC, actor: Mapping[str, torch.Tensor], critic: Optional[Mapping[str, np.ndarray]],
                 log_ent_coef: Optional[np.ndarray]) -> None:
    """Start ``model`` from a policy: the actor, and the critics (target too) and entropy
    coefficient when given (else SB3's fresh ones)."""
    device = model.device
    model.actor.load_state_dict({k: v.to(device) for k, v in actor.items()})
    if critic is not None:
        state = {k: torch.as_tensor(np.asarray(v), device=device) for k, v in critic.items()}
        model.critic.load_state_dict(state)
        model.critic_target.load_state_dict(state)
    if log_ent_coef is not None and model.log_ent_coef is not None:
        with torch.no_grad():
            model.log_ent_coef.copy_(torch.as_tensor(np.asarray(log_ent_coef).reshape(model.log_ent_coef.shape),
                                                     device=device))


class _EpisodeReturns(BaseCallback):
    """The return (sum of rewards) of every finished training episode, of each env process, into
    the TensorBoard run stable-baselines3 writes (:data:`EPISODE_RETURN`, at the env steps so far)."""

    def __init__(self) -> None:
        super().__init__()
        self._writer: Any = None
        self._returns = np.zeros(0)

    def _on_training_start(self) -> None:
        self._writer = next((f.writer for f in self.logger.output_formats
                             if isinstance(f, TensorBoardOutputFormat)), None)
        self._returns = np.zeros(self.training_env.num_envs)

    def _on_step(self) -> bool:
        self._returns += np.asarray(self.locals["rewards"], dtype=np.float64)
        for i in np.flatnonzero(self.locals["dones"]):
            if self._writer is not None:
                self._writer.add_scalar(EPISODE_RETURN, float(self._returns[i]), int(self.num_timesteps))
            self._returns[i] = 0.0
        return True


class _ProgressBar(BaseCallback):
    """tqdm bar over the env steps of one ``learn`` call (SB3's own bar also needs ``rich``)."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self._total = total
        self._bar: Optional[tqdm] = None

    def _on_training_start(self) -> None:
        self._bar = tqdm(total=self._total, desc="sac", unit="step")

    def _on_step(self) -> bool:
        self._bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self._bar.close()


#: the arrays of an SB3 replay buffer that ``save_data`` keeps
_DATA_KEYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def _data_shapes(n: int, obs_dim: int, action_dim: int) -> Dict[str, Tuple[int, ...]]:
    """Shapes of ``n`` saved transitions' arrays (see :func:`_buffer_data`)."""
    return {"observations": (n, obs_dim), "next_observations": (n, obs_dim), "actions": (n, action_dim),
            "rewards": (n,), "dones": (n,), "timeouts": (n,)}


def _buffer_data(buffer: Any) -> Dict[str, np.ndarray]:
    """The transitions an SB3 replay buffer (one env) holds, oldest first, as (N, ...) arrays."""
    n = buffer.buffer_size if buffer.full else buffer.pos
    order = np.r_[buffer.pos:buffer.buffer_size, 0:buffer.pos] if buffer.full else np.arange(n)
    return {k: np.asarray(getattr(buffer, k)[order, 0]).copy() for k in _DATA_KEYS}


def _fill_buffer(buffer: Any, data: Mapping[str, np.ndarray]) -> None:
    """Put saved transitions (oldest first) into an empty SB3 replay buffer, keeping the newest
    ``buffer_size`` of them."""
    n = min(len(data["rewards"]), buffer.buffer_size)
    for k in _DATA_KEYS:
        getattr(buffer, k)[:n, 0] = data[k][len(data[k]) - n:]
    buffer.pos, buffer.full = n % buffer.buffer_size, n == buffer.buffer_size


class _FineTuneSAC(SAC):
    """SB3 SAC whose warm-up acts with the (loaded) policy instead of uniform random actions;
    gradient steps still wait for ``learning_starts``."""

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1):
        return super()._sample_action(0, action_noise, n_envs)


class SACAgent(Agent):
    """stable-baselines3 SAC; acts with the deterministic (mean) policy."""

    name: ClassVar[str] = "sac"
    version: ClassVar[int] = 1
    Config: ClassVar[type] = SACConfig
    checkpoints: ClassVar[bool] = True
    transfers: ClassVar[bool] = True
    fine_tunes: ClassVar[bool] = True

    def __init__(self, config: Any = None, **options: Any) -> None:
        super().__init__(config, **options)
        self._actor: Optional[Actor] = None
        # critics' weights and log entropy coefficient of the policy held (for fine-tuning), or None
        self._critic_state: Optional[Dict[str, np.ndarray]] = None
        self._log_ent_coef: Optional[np.ndarray] = None
        # replay buffer transitions kept with ``save_data`` (name -> (N, ...) array), or None
        self._data: Optional[Dict[str, np.ndarray]] = None

    @classmethod
    def why_not_applicable(cls, env: gym.Env) -> Optional[str]:
        """Why SAC cannot run on ``env`` (not 1-D Box spaces, broken vilc contract), or ``None``."""
        try:
            _binding_of(env)
        except ValueError as exc:
            return str(exc)
        return None

    def train(self, env: gym.Env, budget: int, seed: int) -> Dict[str, Any]:
        """Bind ``env`` and train SAC for exactly ``budget`` env steps: from scratch, or, when
        the agent holds a policy (loaded, trained before, or ``init_from``), continuing from it
        (fine-tuning, see the module docstring).

        The agent changes only when training completes. stable-baselines3 also
        reseeds Python's, NumPy's and torch's global generators with ``seed``.

        Args:
            env: the task env; it is reset with ``seed`` and then stepped by SAC.
            budget: env steps (agent decisions) to train for; 0 trains nothing: :meth:`bind`.
            seed: seed of SAC (networks, replay sampling, exploration) and of both envs' resets.

        Returns:
            ``samples`` (env steps used), ``episodes`` (finished training episodes),
            ``gradient_steps``, ``fine_tuned`` (whether training started from a held or
            ``init_from`` policy) and ``eval``: one record per evaluation with ``samples``
            (env steps trained so far), ``mean_return`` and ``std_return`` over
            ``n_eval_episodes`` deterministic episodes.

        Raises:
            ValueError: for a bad budget or seed, an env SAC cannot run on, or (fine-tuning) an
                env whose dimensions, contract or action bounds differ from the policy's.
            ImportError: if ``tensorboard_log`` is set but ``tensorboard`` is not installed.
        """
        if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or budget < 0:
            raise ValueError(f"budget must be a non-negative number of env steps, got {budget!r}")
        if budget == 0:
            return self.bind(env, seed)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        cfg = self.config
        if cfg.tensorboard_log is not None and importlib.util.find_spec("tensorboard") is None:
            raise ImportError(
                "tensorboard_log needs the 'tensorboard' package, which is not installed "
                "(pip install tensorboard), or set tensorboard_log=None"
            )
        try:
            binding = _binding_of(env)
        except ValueError as exc:
            raise ValueError(f"agent {self.name!r} cannot run on {env_name(env)}: {exc}") from None
        budget, seed = int(budget), int(seed)
        if budget % cfg.n_envs:
            raise ValueError(f"budget ({budget}) must be a multiple of n_envs ({cfg.n_envs}): the env processes "
                             "step together")
        start = self._start_policy(env, binding)
        ckpt = Path(cfg.checkpoint) if cfg.checkpoint else None
        run = {"budget": budget, "seed": seed, "task": getattr(getattr(env, "spec", None), "id", None)}
        resume = _read_sac_checkpoint(ckpt, run) if ckpt is not None else None
        eval_env = self._make_eval_env(env, budget, seed)
        train_env = self._train_env(env)
        try:
            with _torch_threads(cfg.torch_threads):
                model = self._sb3_model(train_env, budget, seed, start, ckpt if resume else None)
                evaluator = None if eval_env is None else _Evaluator(eval_env, cfg.eval_freq, cfg.n_eval_episodes)
                done = 0
                if resume:
                    model.load_replay_buffer(ckpt / _CKPT_BUFFER)
                    done = int(resume["samples"])
                    if evaluator is not None:
                        evaluator.records = list(resume["eval"])
                if budget > done:
                    try:
                        model.learn(total_timesteps=budget - done, tb_log_name="sac", reset_num_timesteps=not resume,
                                    callback=self._callbacks(evaluator, ckpt, run, budget - done))
                    finally:
                        if cfg.tensorboard_log is not None and hasattr(model, "logger"):
                            model.logger.close()  # write out and close the event file
        finally:
            if eval_env is not None:
                eval_env.close()
            if train_env is not env:
                train_env.close()
        self._keep_policy(model, binding)
        return {
            "samples": int(model.num_timesteps),
            "episodes": int(model._episode_num),
            "gradient_steps": int(model._n_updates),
            "fine_tuned": start is not None,
            "eval": [] if evaluator is None else evaluator.records,
        }

    def _sb3_model(self, env: gym.Env, budget: int, seed: int, start: Optional[Tuple[Any, ...]],
                   resume_from: Optional[Path]) -> SAC:
        """stable-baselines3's SAC on ``env``: read from the checkpoint folder ``resume_from``, or
        new with this agent's settings, starting from the policy ``start`` (fine-tuning) if given."""
        cfg = self.config
        algo = SAC if start is None else _FineTuneSAC
        if resume_from is not None:
            return algo.load(resume_from / _CKPT_MODEL, env=env, device=cfg.device)
        model = algo(
            "MlpPolicy",
            env,
            learning_rate=cfg.learning_rate,
            buffer_size=min(cfg.buffer_size, budget + (0 if start is None or start[3] is None
                                                        else len(start[3]["rewards"]))),
            learning_starts=cfg.learning_starts,
            batch_size=cfg.batch_size,
            tau=cfg.tau,
            gamma=cfg.gamma,
            train_freq=cfg.train_freq,
            gradient_steps=cfg.gradient_steps * cfg.n_envs,
            policy_kwargs={"net_arch": list(cfg.net_arch)},
            tensorboard_log=cfg.tensorboard_log,
            seed=seed,
            device=cfg.device,
            verbose=0,
        )
        if start is not None:
            _load_policy(model, *start[:3])
            if start[3] is not None:
                _fill_buffer(model.replay_buffer, start[3])
        return model

    def _callbacks(self, evaluator: Optional[_Evaluator], ckpt: Optional[Path], run: Dict[str, Any],
                   steps: int) -> CallbackList:
        """Evaluation, checkpointing and progress callbacks of a training run of ``steps`` steps."""
        cfg = self.config
        callbacks: List[BaseCallback] = [] if evaluator is None else [evaluator]
        if ckpt is not None:
            callbacks.append(_Checkpointer(ckpt, cfg.checkpoint_freq, run, evaluator))
        if cfg.tensorboard_log is not None:
            callbacks.append(_EpisodeReturns())
        if cfg.progress_bar:
            callbacks.append(_ProgressBar(steps))
        return CallbackList(callbacks)

    def _keep_policy(self, model: SAC, binding: EnvBinding) -> None:
        """Hold the trained actor (deterministic), the critics' weights and the entropy coefficient."""
        model.actor.set_training_mode(False)
        self.binding, self._actor = binding, model.actor
        self._critic_state = {k: v.detach().cpu().numpy().copy() for k, v in model.critic.state_dict().items()}
        self._log_ent_coef = (None if model.log_ent_coef is None
                              else model.log_ent_coef.detach().cpu().numpy().reshape(1).astype(np.float32))
        self._data = _buffer_data(model.replay_buffer) if self.config.save_data else None

    def bind(self, env: gym.Env, seed: int) -> Dict[str, Any]:
        """Bind ``env`` to the held (or ``init_from``) policy without training (a transferred agent)."""
        try:
            binding = _binding_of(env)
        except ValueError as exc:
            raise ValueError(f"agent {self.name!r} cannot run on {env_name(env)}: {exc}") from None
        if self._actor is None and self.config.init_from is None:
            raise ValueError("binding (a train of budget 0) needs a held or init_from policy; this agent has neither")
        if self._actor is None:
            source = SACAgent.load(self.config.init_from)
            self.binding, self._actor = source.binding, source._actor
            self._critic_state, self._log_ent_coef = source._critic_state, source._log_ent_coef
            self._data = source._data
        self._start_policy(env, binding)  # refuses an env the policy does not fit
        self.binding = binding
        return {"samples": 0, "episodes": 0, "gradient_steps": 0, "fine_tuned": True, "eval": []}

    @classmethod
    def from_model(cls, path: str, **options: Any) -> "SACAgent":
        """An agent that starts from the SAC file ``path``: :meth:`bind` binds ``env`` to its
        policy (transfer), ``train`` fine-tunes it."""
        return cls(init_from=str(path), **options)

    @classmethod
    def continue_from(cls, path: str, **options: Any) -> "SACAgent":
        """An agent whose ``train`` continues the SAC file ``path`` (its policy, critics and the
        replay buffer's transitions it kept) and whose file keeps its transitions
        (``save_data``)."""
        return cls.from_model(path, **{**options, "save_data": True})

    def use_checkpoint(self, path: PathLike) -> None:
        """``train`` checkpoints into the folder ``path`` (the ``checkpoint`` option)."""
        self.config = dataclasses.replace(self.config, checkpoint=os.fspath(path))

    @property
    def warmup_steps(self) -> int:
        """The random steps before SAC's first update (``learning_starts``)."""
        return int(self.config.learning_starts)

    def _start_policy(self, env: gym.Env, binding: EnvBinding) -> Optional[Tuple[Any, ...]]:
        """(actor state, critic state or None, log entropy coefficient or None, saved transitions
        or None) to start from: the held policy, else ``init_from``'s, else None (from scratch);
        refuses an env it does not fit."""
        source: Optional[SACAgent] = self if self._actor is not None else None
        where = "the agent's policy"
        if source is None and self.config.init_from is not None:
            where = f"init_from {self.config.init_from}"
            try:
                source = SACAgent.load(self.config.init_from)
            except (OSError, ValueError) as exc:
                raise ValueError(f"SAC init_from: cannot start from {self.config.init_from!r}: {exc}") from None
            if tuple(source.config.net_arch) != tuple(self.config.net_arch):
                raise ValueError(f"{where} has net_arch {tuple(source.config.net_arch)}, this agent "
                                 f"{tuple(self.config.net_arch)}: fine-tuning keeps the saved widths")
        if source is None:
            return None
        diffs = source.binding.differences(binding)
        low, high = _action_bounds(env.action_space)
        space = source._actor.action_space
        if low.shape == space.low.shape and not (np.array_equal(low, space.low) and np.array_equal(high, space.high)):
            diffs.append(f"action bounds [{space.low.tolist()}, {space.high.tolist()}] vs "
                         f"[{low.tolist()}, {high.tolist()}]")
        if diffs:
            raise ValueError(f"cannot fine-tune {where} on {env_name(env)}: other dimensions (saved vs env): "
                             + "; ".join(diffs))
        actor = {k: v.detach().clone() for k, v in source._actor.state_dict().items()}
        return actor, source._critic_state, source._log_ent_coef, source._data

    def _train_env(self, env: gym.Env) -> Any:
        """``env`` itself, or with ``n_envs`` > 1 a ``SubprocVecEnv`` of copies made from its spec
        (refused when it has none, or when a copy's spaces differ from ``env``'s: a wrapper the
        spec does not rebuild)."""
        n = self.config.n_envs
        if n == 1:
            return env
        spec = getattr(env, "spec", None)
        if spec is None:
            raise ValueError(f"n_envs={n} makes copies of the env from its gymnasium spec; {env_name(env)} has none")
        probe = gym.make(spec)
        try:
            same = probe.observation_space == env.observation_space and probe.action_space == env.action_space
        finally:
            probe.close()
        if not same:
            raise ValueError(f"n_envs={n}: an env made from {env_name(env)}'s spec has other spaces than the env "
                             "given (a wrapper its spec does not rebuild); train with n_envs=1")
        return SubprocVecEnv([lambda: gym.make(spec) for _ in range(n)])

    def _make_eval_env(self, env: gym.Env, budget: int, seed: int) -> Optional[DummyVecEnv]:
        """A seeded second env from ``env``'s gymnasium spec, or None when no evaluation falls in the budget."""
        cfg = self.config
        if cfg.eval_freq == 0 or cfg.eval_freq > budget:
            return None
        spec = getattr(env, "spec", None)
        if spec is None:
            warnings.warn(f"{env_name(env)} has no gymnasium spec to build an evaluation env from: "
                          "training without evaluations", stacklevel=3)
            return None
        eval_env = DummyVecEnv([lambda: gym.make(spec)])
        eval_env.seed(seed + _EVAL_SEED_OFFSET)
        return eval_env

    def act(self, obs: np.ndarray, info: Optional[Mapping[str, Any]] = None) -> np.ndarray:
        """Deterministic SAC action (n,): the squashed policy mean in the env's action bounds.

        On a vilc env this is the normalised stiffness action in [-1, 1]^n.
        """
        obs = self._check_obs(obs)
        if not np.all(np.isfinite(obs)):
            raise ValueError(f"observation contains NaN or inf: {obs}")
        action, _ = self._actor.predict(obs.astype(np.float32), deterministic=True)
        return np.asarray(action, dtype=np.float32)

    # -- persistence ------------------------------------------------------------------
    def _arrays(self) -> Dict[str, np.ndarray]:
        arrays = {_ACTOR_PREFIX + k: v.detach().cpu().numpy() for k, v in self._actor.state_dict().items()}
        arrays["action_low"] = self._actor.action_space.low
        arrays["action_high"] = self._actor.action_space.high
        if self._critic_state is not None:
            arrays.update({_CRITIC_PREFIX + k: np.asarray(v, dtype=np.float32) for k, v in self._critic_state.items()})
        if self._log_ent_coef is not None:
            arrays[_ENT_KEY] = np.asarray(self._log_ent_coef, dtype=np.float32)
        if self.config.save_data and self._data is not None:
            arrays.update({_DATA_PREFIX + k: v for k, v in self._data.items()})
        return arrays

    def _restore_arrays(self, arrays: Mapping[str, np.ndarray]) -> None:
        n = self.binding.action_dim
        actor = self._build_actor(gym.spaces.Box(-1.0, 1.0, (n,), np.float32))
        shapes = {_ACTOR_PREFIX + k: tuple(v.shape) for k, v in actor.state_dict().items()}
        expected = {**shapes, "action_low": (n,), "action_high": (n,)}
        critic_shapes: Dict[str, Tuple[int, ...]] = {}
        if any(k.startswith(_CRITIC_PREFIX) for k in arrays):  # written with critics (fine-tunable)
            critic = self._build_critic(gym.spaces.Box(-1.0, 1.0, (n,), np.float32))
            critic_shapes = {_CRITIC_PREFIX + k: tuple(v.shape) for k, v in critic.state_dict().items()}
            expected.update(critic_shapes)
            if _ENT_KEY in arrays:
                expected[_ENT_KEY] = (1,)
        data = {k[len(_DATA_PREFIX):]: np.asarray(v) for k, v in arrays.items() if k.startswith(_DATA_PREFIX)}
        if data:  # written with save_data: the replay buffer's transitions
            n_data = len(data.get("rewards", ()))
            expected.update({_DATA_PREFIX + k: shape
                             for k, shape in _data_shapes(n_data, self.binding.obs_dim, n).items()})
        self._expect_arrays(arrays, expected)
        if not all(np.all(np.isfinite(arrays[k])) for k in list(shapes) + list(critic_shapes)):
            raise ValueError("saved actor or critic weights contain NaN or inf")
        low, high = _checked_bounds(arrays["action_low"], arrays["action_high"])
        actor.action_space = gym.spaces.Box(low, high, dtype=np.float32)
        actor.load_state_dict({k[len(_ACTOR_PREFIX):]: torch.from_numpy(np.asarray(arrays[k], dtype=np.float32))
                               for k in shapes})
        actor.set_training_mode(False)
        self._actor = actor
        self._critic_state = ({k[len(_CRITIC_PREFIX):]: np.asarray(arrays[k], dtype=np.float32) for k in critic_shapes}
                              if critic_shapes else None)
        self._log_ent_coef = np.asarray(arrays[_ENT_KEY], dtype=np.float32) if _ENT_KEY in arrays else None
        self._data = data or None

    def _build_actor(self, action_space: gym.spaces.Box) -> Actor:
        """An SB3 SAC actor of the bound dimensions and configured widths (what ``MlpPolicy`` builds)."""
        obs_space = gym.spaces.Box(-np.inf, np.inf, (self.binding.obs_dim,), np.float32)
        return Actor(obs_space, action_space, net_arch=list(self.config.net_arch),
                     features_extractor=FlattenExtractor(obs_space), features_dim=self.binding.obs_dim,
                     activation_fn=torch.nn.ReLU).to(self.config.device)

    def _build_critic(self, action_space: gym.spaces.Box) -> ContinuousCritic:
        """SB3 SAC's twin Q networks of the bound dimensions and configured widths."""
        obs_space = gym.spaces.Box(-np.inf, np.inf, (self.binding.obs_dim,), np.float32)
        return ContinuousCritic(obs_space, action_space, net_arch=list(self.config.net_arch),
                                features_extractor=FlattenExtractor(obs_space), features_dim=self.binding.obs_dim,
                                activation_fn=torch.nn.ReLU, n_critics=_N_CRITICS, share_features_extractor=False)

    @classmethod
    def load(cls: Type[A], path: PathLike, env: Optional[gym.Env] = None) -> A:
        """Restore a saved SAC agent (``train`` then fine-tunes it); with ``env`` (vilc or plain),
        refuse other dimensions or bounds.

        Raises:
            FileNotFoundError: if ``path`` does not exist.
            ValueError: for a corrupt or foreign file, or one saved for other dimensions
                or action bounds than ``env``'s.
        """
        agent = super().load(path)
        if env is not None:
            diffs = agent.binding.differences(_binding_of(env))
            low, high = _action_bounds(env.action_space)
            space = agent._actor.action_space
            if low.shape == space.low.shape and not (np.array_equal(low, space.low)
                                                     and np.array_equal(high, space.high)):
                diffs.append(f"action bounds [{space.low.tolist()}, {space.high.tolist()}] vs "
                             f"[{low.tolist()}, {high.tolist()}]")
            if diffs:
                raise ValueError(
                    f"{path}: saved for other dimensions than {env_name(env)} (saved vs env): " + "; ".join(diffs)
                )
        return agent

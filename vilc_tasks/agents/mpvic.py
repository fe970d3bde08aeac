"""Deep model-predictive VIC (MPVIC, thesis ch. 11, Algorithms 6 and 7).

Model: a PENN of the VIC closed loop, predicting the change of s = [x, dx/dt]
(m, m/s, world frame) over one decision from (x_goal - x, dx/dt, f_ext, ln K),
K the full 3-axis stiffness (N/m): adapted axes from the action, the others
from the env's ``fixed_stiffness``. The goal enters as the offset x_goal - x
(the thesis gives the model s and s_r separately): the impedance law depends
only on that offset, and the model then transfers to tasks whose goal lies
elsewhere in the workspace. The stiffness enters as its logarithm: K spans two
decades and the loop's time constant goes with 1 / sqrt(K).

The impedance law (thesis eq. 6.5) is odd in (x_goal - x, dx/dt, f_ext) at a
given K: mirroring all three mirrors the change of s. Every fit therefore sees
each transition twice, as measured and mirrored (:func:`mirror_transitions`);
without that, a member's small bias at rest reads as drift at low stiffness
and the planner stiffens for nothing.

Rollouts propagate the member means (``sample_noise=False``): the impedance
loop is deterministic given f_ext and K, and sampled aleatoric noise would be
charged by the cost as position error, again most at low stiffness.

Model learning (Algorithm 6), on the training-mode env (CartesianCompliance
with ``force_profile="train"``, or :class:`~vilc_tasks.toys.impedance.ImpedanceToy`
with push "train"): random episodes, then episodes of CEM-MPC maximising the
ensemble disagreement rho (eq. 11.1), the model refit after each (or on the schedule
``refit_growth``, warm-started and early-stopped on held-out transitions). A transition
pairs the state before the step with the force and goal that acted during it,
those the next observation senses (see ``ModelBasedAgent._training_set``). With
``exploration="adaptive"`` the objective is eps rho + (1 - eps) r (eq. 3.2)
with eps = rho_m / rho_max (eq. 3.3), rho_m the mean disagreement on the
random-controller data (the region of interest) and rho_max its largest value
so far.

Control (Algorithm 7): CEM-MPC over the model with TS-inf particles, f_ext
and the goal held at their sensed values over the horizon, cost eq. 11.2 as
the task's own pure reward on the synthesised observations.

Transfer: the saved agent file holds the model; ``MPVICAgent(model_path=file)``
(or :meth:`MPVICAgent.from_model`) trains on any other vilc task by binding
only - no samples, no learning - whatever its adapted DoFs.
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Dict, Mapping, Optional, Tuple

import gymnasium as gym
import numpy as np
import torch

from vilc_tasks.agents.base import EnvBinding, PathLike
from vilc_tasks.agents.checkpoint import read_checkpoint, run_identity, write_checkpoint
from vilc_tasks.agents.model_based import ModelBasedAgent, MPCConfig, collect_episode, task_reward_fn
from vilc_tasks.agents.penn import PENN
from vilc_tasks.agents.rollout import AnalyticDynamics, ensemble_disagreement
from vilc_tasks.agents.training_log import logs_training
from vilc_tasks.controllers.point_mass import impedance_step
from vilc_tasks.controllers.vic import action_to_stiffness

STATE_PARTS: Tuple[str, ...] = ("eef_pos", "eef_vel")
HELD_PARTS: Tuple[str, ...] = ("f_ext", "goal_pos")  # taken as given, held at their sensed values when planning
MODEL_IN, MODEL_OUT = 12, 6
EXPLORATION = ("disagreement", "adaptive")
MIRRORED_INPUTS = slice(0, 9)  # x_goal - x, dx/dt and f_ext change sign under mirroring; ln K does not
# Planner settings: "thesis" = ch. 11; "fast" measured by benchmarks/mpc_speed.py: >= 10 Hz with one torch
# thread (13 Hz with the 5 x 3x256 model) on these 2-core machines; it gives up half the population, half the
# CEM iterations and 3/4 of the particles.
PRESETS: Dict[str, Dict[str, int]] = {
    "thesis": dict(population=200, elites=40, iterations=10, horizon=5, particles=20),
    "fast": dict(population=100, elites=20, iterations=5, horizon=5, particles=5),
}


@dataclass
class MPVICConfig(MPCConfig):
    """Options of :class:`MPVICAgent` (planner and PENN options: see :class:`MPCConfig`).

    Attributes:
        sample_noise: False (default): rollouts propagate member means (see the module docstring).
        batch_size: 32 (default): a few hundred transitions must still give the fit enough
            gradient steps per epoch.
        preset: "thesis" or "fast": sets population, elites, iterations, horizon and
            particles (overriding those fields); None keeps the fields as given.
        exploration: "disagreement" (Algorithm 6) or "adaptive" (eq. 3.2-3.3).
        explore_particles: particles per sequence while exploring (every member
            evaluates every particle there, so fewer are needed).
        model_path: an MPVIC agent file whose model to reuse; ``train`` then only binds.
        checkpoint: path of a training checkpoint (``.npz``: data, model, exploration state),
            written after every episode; a ``train`` with the same budget, seed and task
            resumes from it with the same result. None: no checkpoint.
    """

    preset: Optional[str] = None
    sample_noise: bool = False
    batch_size: int = 32
    exploration: str = "disagreement"
    explore_particles: int = 5
    model_path: Optional[str] = None
    checkpoint: Optional[str] = None

    def __post_init__(self) -> None:
        if self.preset is not None:
            if self.preset not in PRESETS:
                raise ValueError(f"unknown preset {self.preset!r}; valid presets are {sorted(PRESETS)}")
            for key, value in PRESETS[self.preset].items():
                setattr(self, key, value)
        if self.exploration not in EXPLORATION:
            raise ValueError(f"unknown exploration {self.exploration!r}; valid ones are {list(EXPLORATION)}")
        if self.explore_particles <= 0 or self.explore_particles % self.ensemble_size:
            raise ValueError(
                f"explore_particles ({self.explore_particles}) must be a positive multiple of "
                f"ensemble_size ({self.ensemble_size})"
            )
        super().__post_init__()


class _ImpedanceFeatures:
    """Observation -> impedance model quantities for one binding (torch, batched)."""

    def __init__(self, binding: EnvBinding, fixed_stiffness: np.ndarray) -> None:
        lay = binding.obs_layout
        self.pos, self.vel, self.f, self.goal = (slice(*lay[k]) for k in ("eef_pos", "eef_vel", "f_ext", "goal_pos"))
        self.axes = list(binding.axis_indices())
        self.fixed = torch.as_tensor(fixed_stiffness, dtype=torch.float32)
        self.k_min = torch.as_tensor(binding.action_low, dtype=torch.float32)
        self.k_max = torch.as_tensor(binding.action_high, dtype=torch.float32)
        self.state_index = torch.cat([torch.arange(*lay[k]) for k in STATE_PARTS])

    def stiffness(self, action: torch.Tensor) -> torch.Tensor:
        """Full 3-axis stiffness (..., 3) in N/m for normalised actions (..., n)."""
        K = self.fixed.expand(*action.shape[:-1], 3).clone()
        K[..., self.axes] = action_to_stiffness(action, self.k_min, self.k_max)
        return K

    def model_input(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """(x_goal - x [m], dx/dt [m/s], f_ext [N], ln K [K in N/m]): (..., 12)."""
        o = obs
        return torch.cat(
            [o[..., self.goal] - o[..., self.pos], o[..., self.vel], o[..., self.f], torch.log(self.stiffness(action))],
            -1,
        )


def mirror_transitions(x: np.ndarray, y: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """The transitions (x, y) followed by their mirror images (impedance law odd in offset, velocity, force).

    Args:
        x: model inputs (N, 12) as built by the MPVIC features.
        y: changes of s (N, 6), m and m/s.

    Returns:
        (2N, 12) inputs and (2N, 6) targets: the given rows, then the mirrored ones.
    """
    mirrored = x.copy()
    mirrored[:, MIRRORED_INPUTS] = -mirrored[:, MIRRORED_INPUTS]
    return np.concatenate([x, mirrored]), np.concatenate([y, -y])


def analytic_impedance_dynamics(
    binding: EnvBinding, fixed_stiffness: np.ndarray, mass: float = 1.0, substeps: int = 10
) -> AnalyticDynamics:
    """The exact closed loop of :func:`~vilc_tasks.controllers.point_mass.impedance_step` as MPVIC's model.

    Args:
        binding: the env's binding (layout, bounds, control_dt).
        fixed_stiffness: (3,) stiffness of all axes before adaptation (N/m).
        mass: apparent mass (kg).
        substeps: integration substeps per decision.
    """
    feats = _ImpedanceFeatures(binding, fixed_stiffness)

    def step(obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        pos, vel = impedance_step(
            obs[..., feats.pos], obs[..., feats.vel], obs[..., feats.f], obs[..., feats.goal],
            feats.stiffness(action), mass, binding.control_dt, substeps,
        )
        nxt = obs.clone()
        nxt[..., feats.pos], nxt[..., feats.vel] = pos, vel
        return nxt

    return AnalyticDynamics(step)


class MPVICAgent(ModelBasedAgent):
    """Deep MPVIC: a task-independent PENN impedance model + CEM-MPC on the task cost."""

    name: ClassVar[str] = "mpvic"
    Config: ClassVar[type] = MPVICConfig
    planner: ClassVar[bool] = True
    explores: ClassVar[bool] = True  # model learning plans on the ensemble disagreement
    checkpoints: ClassVar[bool] = True
    transfers: ClassVar[bool] = True

    def __init__(self, config: Any = None, **options: Any) -> None:
        super().__init__(config, **options)
        self.fixed_stiffness: Optional[np.ndarray] = None

    @classmethod
    def from_model(cls, path: str, **options: Any) -> "MPVICAgent":
        """An agent that reuses the model of the MPVIC file ``path`` (``train`` only binds: :meth:`bind`)."""
        return cls(model_path=str(path), **options)

    def use_checkpoint(self, path: PathLike) -> None:
        """``train`` checkpoints into ``path`` (the ``checkpoint`` option)."""
        self.config = dataclasses.replace(self.config, checkpoint=os.fspath(path))

    def bind(self, env: gym.Env, seed: int) -> Dict[str, Any]:
        """Bind ``env`` to the pre-trained model of ``model_path`` (0 samples).

        Raises:
            ValueError: for an agent without ``model_path`` (:meth:`train` learns the model).
        """
        if self.config.model_path is None:
            raise ValueError("agent 'mpvic' binds a pre-trained model (model_path); without one, train learns it")
        self._bind_task(env, seed)
        self.set_model(self.read_model(self.config.model_path))
        self.reset()
        return {"samples": 0, "pretrained": True}

    @staticmethod
    def read_model(path: str) -> PENN:
        """The impedance model of an MPVIC agent file, or of a bare PENN file.

        Raises:
            ValueError: if the file holds another agent or a model of other dimensions.
        """
        with np.load(path, allow_pickle=False) as data:
            is_agent = "__meta__" in data.files
        if is_agent:
            return MPVICAgent.load(path).model
        return PENN.load(path, in_dim=MODEL_IN, out_dim=MODEL_OUT)

    @classmethod
    def _why_not(cls, binding: EnvBinding, env: gym.Env) -> Optional[str]:
        missing = [k for k in ("eef_pos", "eef_vel", "f_ext", "goal_pos") if k not in binding.obs_layout]
        if missing:
            return f"the observation lacks {missing}"
        if binding.non_translational_dofs():
            return f"it adapts translational stiffness only, but the task adapts {binding.adapted_dofs}"
        fixed = np.asarray(getattr(env.unwrapped, "fixed_stiffness", np.zeros(0)), dtype=float)
        if fixed.shape != (3,):
            return "the env exposes no (3,) fixed_stiffness for the non-adapted axes"
        if getattr(env.unwrapped, "weights", None) is None:
            return "the env exposes no cost weights (weights) for the task cost"
        return None

    def _model_dims(self) -> Tuple[int, int]:
        return MODEL_IN, MODEL_OUT

    def _layout(self):
        feats = _ImpedanceFeatures(self._require_binding(), self.fixed_stiffness)
        return feats.model_input, feats.state_index

    def _held_parts(self) -> Tuple[str, ...]:
        return HELD_PARTS

    def _training_set(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray
    ) -> Tuple[np.ndarray, np.ndarray]:
        return mirror_transitions(*super()._training_set(obs, actions, next_obs))

    def _bind_task(self, env: gym.Env, seed: int) -> EnvBinding:
        binding = self._bind(env)
        self.fixed_stiffness = np.asarray(env.unwrapped.fixed_stiffness, dtype=float).copy()
        self.weights = env.unwrapped.weights
        self.reward_fn = task_reward_fn(binding, self.weights)
        self._start_planner(seed)
        return binding

    def use_analytic_model(self, env: gym.Env, mass: float = 1.0, substeps: int = 10, seed: int = 0) -> None:
        """Bind ``env`` and plan with the exact impedance toy dynamics instead of a PENN (the
        planner's samples seeded by ``seed``)."""
        binding = self._bind_task(env, seed=seed)
        self.set_dynamics(analytic_impedance_dynamics(binding, self.fixed_stiffness, mass, substeps))
        self.reset()

    @logs_training
    def train(self, env: gym.Env, budget: int, seed: int) -> Dict[str, Any]:
        """Algorithm 6 within ``budget`` env steps; with a pre-trained model, bind only (0 samples).

        With ``tensorboard_log`` it logs what :class:`~vilc_tasks.agents.model_based.ModelBasedAgent`
        names, and ``planner/disagreement_weight`` (eps) of every exploring episode.
        """
        if self.config.model_path is not None:
            return self.bind(env, seed)
        self._bind_task(env, seed)
        self.model = None
        cfg = self.config
        rng = np.random.default_rng(seed)
        n = self._require_binding().action_dim
        data, roi, eps_history = [], None, []
        samples, episode, rho_max = 0, 0, 0.0
        ckpt = Path(cfg.checkpoint) if cfg.checkpoint else None
        run = run_identity(env, budget, seed, n)
        self._start_fits()
        if ckpt is not None and ckpt.exists():
            meta, data, model = read_checkpoint(ckpt, run)
            samples, episode, eps_history, rho_max = meta["samples"], meta["episode"], meta["eps"], meta["rho_max"]
            rng.bit_generator.state = meta["rng"]
            self._start_fits(meta.get("fitted_at"))
            self._fit_log.update(meta.get("fit_log", {}))  # the fits before the checkpoint count too
            if model is not None:
                self.set_model(model)
        while samples < budget:
            planned = None
            if episode < cfg.random_episodes:
                policy = lambda obs: rng.uniform(-1, 1, n).astype(np.float32)  # noqa: E731
            else:
                self._fit_if_due(data, seed + episode)
                if roi is None:  # the region of interest: the inputs of the random episodes
                    first = data[: cfg.random_episodes]
                    roi = torch.as_tensor(self._inputs(*[np.concatenate(c) for c in list(zip(*first))[:2]]))
                eps = 1.0
                if cfg.exploration == "adaptive":
                    with torch.no_grad():
                        mean, _ = self.model.predict(roi)
                        rho_m = float(ensemble_disagreement(mean / self.model.y_std).mean())
                    rho_max = max(rho_max, rho_m)
                    eps = rho_m / rho_max if rho_max > 0 else 1.0
                eps_history.append(eps)
                self._disagreement_weight = eps
                self.reset()
                policy = lambda obs: self._plan(np.asarray(obs, float), cfg.explore_particles)  # noqa: E731
                planned = self._planner_counters()
            o, a, nx, ret = collect_episode(env, policy, budget - samples, seed + episode)
            data.append((o, a, nx))
            samples += len(o)
            episode += 1
            self._log_episode(ret, samples, planned)
            if planned is not None:
                self._log.scalar("planner/disagreement_weight", self._disagreement_weight, samples)
            if ckpt is not None:
                write_checkpoint(ckpt, {**run, "samples": samples, "episode": episode, "eps": eps_history,
                                        "rho_max": rho_max, "rng": rng.bit_generator.state,
                                        "fitted_at": self._fitted_at, "fit_log": self._fit_log}, data, self.model)
        fit = self._fit(data, seed + episode)
        self._disagreement_weight = 0.0
        self.reset()
        return {"samples": samples, "episodes": episode, "eps": eps_history, "final_fit": fit, **self._fit_stats()}

    def act(self, obs: np.ndarray, info: Optional[Mapping[str, Any]] = None) -> np.ndarray:
        """Stiffness action of Algorithm 7: first step of the CEM-MPC plan on the task cost."""
        return self._plan(self._held_force(self._check_obs(obs)))

    def explore_act(self, obs: np.ndarray) -> np.ndarray:
        """An action of model learning (Algorithm 6) at eps = 1: the first step of the CEM-MPC plan
        maximising the ensemble disagreement alone. It scores every member on every member's
        trajectory, about ``ensemble_size`` times the model work of :meth:`act` (what
        ``vilc-bench --estimate`` times for the training steps)."""
        weight, self._disagreement_weight = self._disagreement_weight, 1.0
        try:
            return self._plan(self._check_obs(obs), self.config.explore_particles)
        finally:
            self._disagreement_weight = weight

    def _arrays(self) -> Dict[str, np.ndarray]:
        arrays = super()._arrays()
        arrays["fixed_stiffness"] = self.fixed_stiffness
        return arrays

    def _restore_arrays(self, arrays: Mapping[str, np.ndarray]) -> None:
        fixed = np.asarray(arrays.get("fixed_stiffness", np.zeros(0)), dtype=float)
        if fixed.shape != (3,):
            raise ValueError(f"MPVIC file needs a (3,) fixed_stiffness array, got shape {fixed.shape}")
        self.fixed_stiffness = fixed
        super()._restore_arrays({k: v for k, v in arrays.items() if k != "fixed_stiffness"})

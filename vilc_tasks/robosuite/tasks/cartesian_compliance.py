"""CartesianCompliance: hold a pose while external forces push the end-effector."""
from __future__ import annotations

from typing import Any, Dict, Optional, Sequence

import numpy as np
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv

from vilc_tasks.core import FORCE_PROFILES, PushProfile  # noqa: F401 (FORCE_PROFILES re-exported)
from vilc_tasks.robosuite.scene import VilcTask, setup_task, table_model
from vilc_tasks.specs.tasks import CARTESIAN_COMPLIANCE



class CartesianCompliance(VilcTask, ManipulationEnv):
    """**Task card - CartesianCompliance** (thesis ch. 11, task a)

    **Overview**: a Panda arm under force-based VIC holds its end-effector at a
    goal pose while external forces push it. It must be compliant (low K) and
    still stay close to the goal: the cost trades deviation against stiffness.

    **Adapted stiffness**: K_x, K_y, K_z in [20, 2000] N/m; orientation fixed.

    **Force profiles** (force applied as a pure force at the end-effector point):
      - ``"train"``: a force ~ U(-20, 20) N per axis and a goal offset ~ U(-0.1, 0.1) m per axis,
        both drawn anew at every control step (model-learning mode of thesis ch. 11, Alg. 6: "excited
        at every time-step"); ``resample_period=T`` (s) holds each draw T s instead (1.0: the 1 s hold);
      - ``"sinusoid"``: evaluation, ``amplitude`` (10 N) sine at ``frequency`` Hz on each axis
        (phases 0, 2pi/3, 4pi/3) plus uniform noise +-``noise`` (5 N) drawn every agent step;
      - ``"constant"``: the constant ``force=(fx, fy, fz)`` (N) from t = 0;
      - ``"none"``: no external force.

    **Randomisation**: the train forces and goals and the sinusoid noise, from the reset seed.

    **Episode**: 10 s at 10 Hz (100 steps). **Metrics**: deviation (m), max/mean deviation,
    mean stiffness (N/m). No success criterion: this is a regulation task.

    **robosuite conventions** (see :class:`~vilc_tasks.robosuite.scene.VilcTask`): ``robots`` is one of
    Panda, Sawyer, UR5e, IIWA, Kinova3, Jaco; ``seed`` fixes the model, resets and steps;
    ``reward_scale`` s > 0 multiplies the reward (None: unscaled); the reward is dense only
    (``reward_shaping=False`` raises ``ValueError``); ``use_object_obs`` (default True) adds the
    flat observation as ``task_obs`` / ``object-state``.
    """

    SPEC = CARTESIAN_COMPLIANCE
    GRIPPER_COMMAND = -1.0

    def __init__(
        self,
        robots: Any = "Panda",
        force_profile: str = "sinusoid",
        force: Sequence[float] = (0.0, 0.0, 0.0),
        amplitude: float = 10.0,
        frequency: float = 0.25,
        noise: float = 5.0,
        resample_period: Optional[float] = None,
        force_range: float = 20.0,
        goal_range: float = 0.1,
        alpha_Q: Optional[float] = None,
        alpha_R: Optional[float] = None,
        controller_overrides: Optional[Dict[str, Any]] = None,
        gripper_types: Any = "default",
        controller_configs: Optional[dict] = None,
        control_freq: float = 10.0,
        horizon: Optional[int] = None,
        **kwargs: Any,
    ) -> None:
        self.profile = PushProfile(force_profile, force, amplitude, frequency, noise, resample_period,
                                   force_range, goal_range)
        self.force_profile = force_profile
        self._t = 0.0
        super().__init__(**setup_task(
            self, self.SPEC, robots, kwargs, alpha_Q=alpha_Q, alpha_R=alpha_R,
            controller_overrides=controller_overrides, controller_configs=controller_configs,
            control_freq=control_freq, horizon=horizon, gripper_types=gripper_types,
        ))

    # --- robosuite hooks, in their usual order ------------------------------------------------
    def _load_model(self) -> None:
        super()._load_model()
        self.model = table_model(self)

    def _reset_internal(self) -> None:
        super()._reset_internal()
        self.core.settle()
        self._t = 0.0
        self.profile.reset()
        self.core.apply_push(np.zeros(3))

    def _pre_action(self, action: np.ndarray, policy_step: bool = False) -> None:
        core = self.core
        if policy_step:
            core.set_action(action[: self.SPEC.n_adapted])
            self.profile.begin_step(core)
        core.apply_push(self.profile.substep(self._t, core))
        super()._pre_action(action, policy_step)
        self._t += self.model_timestep

    def external_force(self, t: float) -> np.ndarray:
        """External force (N, world) of the current profile at time t (s)."""
        return self.profile.force(t)

    # --- vilc interface ---------------------------------------------------------------------
    def vilc_observation(self) -> np.ndarray:
        return self.core.observation()

    def episode_metrics(self) -> Dict[str, float]:
        return self.core.episode_metrics()

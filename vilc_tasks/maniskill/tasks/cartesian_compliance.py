"""CartesianCompliance on ManiSkill: hold a pose while external forces push the end-effector."""
from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np
from mani_skill.utils.registration import register_env

from vilc_tasks.core import PushProfile
from vilc_tasks.maniskill.scene import VilcManiSkillEnv
from vilc_tasks.specs.tasks import CARTESIAN_COMPLIANCE


@register_env("VILC-CartesianCompliance-v1", max_episode_steps=CARTESIAN_COMPLIANCE.horizon)
class CartesianComplianceEnv(VilcManiSkillEnv):
    """**Task card - CartesianCompliance** (thesis ch. 11, task a; ManiSkill / SAPIEN)

    The robosuite task's twin (:class:`vilc_tasks.robosuite.tasks.CartesianCompliance`):
    a Panda under force-based VIC (control mode ``"vic"``, K_x, K_y, K_z in [20, 2000] N/m)
    holds its end-effector at a goal while external forces push it (a pure force at the
    end-effector point, applied every physics substep). Force profiles ``"train"``,
    ``"sinusoid"`` (default), ``"constant"``, ``"none"`` as on robosuite (:class:`PushProfile`);
    ``"train"`` draws a new force and goal at every control step unless ``resample_period`` (s)
    asks for a hold.

    **Episode**: 10 s at 10 Hz (100 steps), physics at 500 Hz. **Observation**: the spec's flat
    layout. **Reward**: -C (thesis eq. 11.2). No success criterion.
    """

    SPEC = CARTESIAN_COMPLIANCE
    GRIPPER_COMMAND = -1.0
    TASK_STATE = ("profile._next_resample", "profile._noise", "profile._train_force")

    def __init__(self, *args: Any, force_profile: str = "sinusoid", force: Sequence[float] = (0.0, 0.0, 0.0),
                 amplitude: float = 10.0, frequency: float = 0.25, noise: float = 5.0,
                 resample_period: Optional[float] = None, force_range: float = 20.0, goal_range: float = 0.1,
                 **kwargs: Any) -> None:
        self.profile = PushProfile(force_profile, force, amplitude, frequency, noise, resample_period,
                                   force_range, goal_range)
        self.force_profile = force_profile
        super().__init__(*args, **kwargs)

    def _episode_start(self) -> None:
        self.profile.reset()

    def _pre_step(self, action: np.ndarray) -> None:
        self.profile.begin_step(self.core)

    def _substep_hook(self) -> None:
        self.core.apply_push(self.profile.substep(self._t, self.core))

    def external_force(self, t: float) -> np.ndarray:
        """External force (N, world) of the current profile at time t (s)."""
        return self.profile.force(t)

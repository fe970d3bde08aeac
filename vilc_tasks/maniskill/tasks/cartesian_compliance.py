"""CartesianCompliance on ManiSkill: hold a pose while external forces push the end-effector."""
from __future__ import annotations

from vilc_tasks.maniskill.base import ManiSkillTask, register_task
from vilc_tasks.specs.cartesian_compliance import CartesianComplianceMixin, CartesianComplianceParams


@register_task(CartesianComplianceParams)
class CartesianCompliance(CartesianComplianceMixin, ManiSkillTask):
    """**Task card - CartesianCompliance** (thesis ch. 11, task a; ManiSkill / SAPIEN)

    The robosuite task's twin (:class:`vilc_tasks.robosuite.tasks.CartesianCompliance`):
    a Panda under force-based VIC (control mode ``"vic"``, K_x, K_y, K_z in [20, 2000] N/m)
    holds its end-effector at a goal while external forces push it (a pure force at the
    end-effector point, applied every physics substep). Force profiles ``"train"``,
    ``"sinusoid"`` (default), ``"constant"``, ``"none"`` as on robosuite (:class:`ExternalForceProfile`);
    ``"train"`` draws a new force and goal at every control step unless ``resample_period`` (s)
    asks for a hold.

    **Episode**: 10 s at 10 Hz (100 steps), physics at 500 Hz. **Observation**: the spec's flat
    layout. **Reward**: -C (thesis eq. 11.2). No success criterion.
    """

    GRIPPER_COMMAND = -1.0
    TASK_STATE = ("profile._next_resample", "profile._noise", "profile._train_force")

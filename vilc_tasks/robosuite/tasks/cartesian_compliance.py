"""CartesianCompliance: hold a pose while external forces push the end-effector."""
from __future__ import annotations

from robosuite.environments.manipulation.manipulation_env import ManipulationEnv

from vilc_tasks.robosuite.base import RobosuiteTask, register_task, table_model
from vilc_tasks.specs.cartesian_compliance import CartesianComplianceMixin, CartesianComplianceParams


@register_task(CartesianComplianceParams)
class CartesianCompliance(CartesianComplianceMixin, RobosuiteTask, ManipulationEnv):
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

    **Parameters**: :class:`~vilc_tasks.specs.cartesian_compliance.CartesianComplianceParams`
    (``force_profile``, ``force``, ``amplitude``, ``frequency``, ``noise``, ``resample_period``,
    ``force_range``, ``goal_range``), by keyword; also ``gripper_types``.

    **Randomisation**: the train forces and goals and the sinusoid noise, from the reset seed.

    **Episode**: 10 s at 10 Hz (100 steps). **Metrics**: deviation (m), max/mean deviation,
    mean stiffness (N/m). No success criterion: this is a regulation task.

    **robosuite conventions** (see :class:`~vilc_tasks.robosuite.base.RobosuiteTask`): ``robots`` is one of
    Panda, Sawyer, UR5e, IIWA, Kinova3, Jaco; ``seed`` fixes the model, resets and steps;
    ``reward_scale`` s > 0 multiplies the reward (None: unscaled); the reward is dense only
    (``reward_shaping=False`` raises ``ValueError``); ``use_object_obs`` (default True) adds the
    flat observation as ``task_obs`` / ``object-state``.
    """

    GRIPPER_COMMAND = -1.0
    GRIPPER_CHOICE = True

    # --- scene --------------------------------------------------------------------------------
    def _load_model(self) -> None:
        super()._load_model()
        self.model = table_model(self)

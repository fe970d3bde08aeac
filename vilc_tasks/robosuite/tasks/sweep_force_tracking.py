"""SweepForceTracking: press a spherical tip on a compliant surface with 3 N, then sweep 5 cm."""
from __future__ import annotations

from typing import Any

import numpy as np
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.utils.mjcf_utils import new_element

from vilc_tasks.robosuite.base import RobosuiteTask, register_task, table_model
from vilc_tasks.robosuite.mjcf import SpringSurfaceObject
from vilc_tasks.specs.sweep import (
    SweepForceTrackingParams,
    SweepTaskMixin,
)

#: contact of the tip with the plate: MuJoCo's default critically damped soft contact (time constant
#: 0.02 s), much stiffer than the spring; stiffer settings made the light plate chatter while sliding
TIP_SOLREF = (0.02, 1.0)


@register_task(SweepForceTrackingParams)
class SweepForceTracking(SweepTaskMixin, RobosuiteTask, ManipulationEnv):
    """**Task card - SweepForceTracking** (thesis ch. 9)

    **Overview**: the Panda carries a rod with a 15 mm spherical tip (``SweepTipGripper``)
    5 mm above a flat compliant surface. Phase 1 (0 - ``contact_time`` s): establish
    contact and reach the desired force f_d = 3 N along z. Phase 2: sweep 5 cm along +x
    (smooth cubic profile: 2 cm/s on average, 3 cm/s at most) while tracking f_d and holding
    y and the orientation; then hold.

    **Surface**: a plate on a vertical spring-damper (``SpringSurfaceObject``) of known
    stiffness ``surface_stiffness`` (N/m, default 1000) and damping ``surface_damping``
    (N s/m, default 5): the normal force is k * deflection + d * deflection rate. The tip
    touches it through a stiff, damped soft contact (a few N/mm, so the spring dominates)
    with Coulomb friction ``friction`` (0.1).

    **Controller** (``controller=``):
      - ``"vic_force"``: VIC with the adaptive law on z (SPEC 1.2); the z reference lies
        ``reference_depth`` (2 cm) below the resting surface; hand-set gains gamma_P = 1.5e-4 m^2 s,
        gamma_D = 5e-2 m^2/s; the action sets (gamma_P, gamma_D),
        log-uniformly over [1e-5, 1e-1] m^2 s x [1e-3, 1] m^2/s;
      - ``"hfmc"``: hybrid force/motion control (SPEC 1.3), told the surface stiffness; hand-set
        gains K_lambda = 100 1/s^2, D_lambda = 20 1/s;
        the action sets (K_lambda, D_lambda), log-uniformly over [1, 2000] 1/s^2 x [0.5, 200] 1/s.

    **Parameters**: :class:`~vilc_tasks.specs.sweep.SweepForceTrackingParams` (``controller``,
    ``param_mode``, ``desired_force``, ``surface_stiffness``, ``surface_damping``, ``friction``,
    ``force_noise_var``, ``approach_gap``, ``reference_depth``, ``contact_time``, ``sweep_length``,
    ``sweep_time``, ``steady_band``), by keyword.

    **Parameter mode** (``param_mode=``): ``"episode"`` holds the first action of the
    episode for its whole length (what PILCO-style agents learn); ``"step"`` applies
    every action.

    **Sensing**: Gaussian noise of variance ``force_noise_var`` (0.015 N^2, thesis) on each
    force component of the reading the controller and the observation see; metrics use
    the noise-free contact force.

    **Episode**: 5 s at 10 Hz (50 steps): 2 s contact, 2.5 s sweep (2 cm/s), 0.5 s hold.

    **Metrics** (info and episode summary): force MSE over the episode and per phase (N^2),
    time to steady state (s, |F - f_d| within ``steady_band`` = 0.3 N from then to the
    end of the episode), overshoot (N above f_d in phase 1), steady-state force variance (N^2, phase 1
    after steady state and phase 2), RMS motion tracking error in the plane (m, phase 2).

    **Measured figures**: docs/measurements.md (SweepForceTracking).

    **robosuite conventions** (see :class:`~vilc_tasks.robosuite.base.RobosuiteTask`): ``robots`` is one of
    Panda, Sawyer, UR5e, IIWA, Kinova3, Jaco; ``seed`` fixes the model, resets and steps;
    ``reward_scale`` s > 0 multiplies the reward (None: unscaled); the reward is dense only
    (``reward_shaping=False`` raises ``ValueError``); ``use_object_obs`` (default True) adds the
    flat observation as ``task_obs`` / ``object-state``.
    """

    GRIPPER_TYPES = "SweepTipGripper"
    # the task sets the gains (held in "episode" mode) and the pose reference itself
    ROBOT_SETS_GOAL = False

    # --- scene --------------------------------------------------------------------------------
    def _load_model(self) -> None:
        super()._load_model()
        self.surface = SpringSurfaceObject("surface", self.surface_stiffness, self.surface_damping)
        self.model = table_model(self, [self.surface])
        tip = self.robots[0].gripper["right"].naming_prefix + "tip"
        self.model.contact.append(new_element(
            "pair", name="tip_surface", geom1=tip, geom2="surface_plate", condim="3",
            friction=f"{self.friction} {self.friction} 0.005 0.0001 0.0001",
            solref=f"{TIP_SOLREF[0]} {TIP_SOLREF[1]}",
        ))

    def _setup_references(self) -> None:
        super()._setup_references()
        m = self.sim.model
        self.surface_body = m.body_name2id(self.surface.root_body)
        self.press_qpos = m.get_joint_qpos_addr("surface_press")
        self.press_qvel = m.get_joint_qvel_addr("surface_press")
        pair = self.sim.model._model.pair("tip_surface")
        self.tip_radius = float(self.sim.model._model.geom_size[pair.geom1[0], 0])

    def surface_deflection(self) -> float:
        """How far the surface is pressed in (m, positive down)."""
        return -float(self.sim.data.qpos[self.press_qpos])

    def _place_surface(self) -> None:
        """Put the resting surface top ``approach_gap`` below the tip's lowest point."""
        tip = self.core.arm.state.pos
        top = tip[2] - self.tip_radius - self.approach_gap
        self.sim.model.body_pos[self.surface_body] = [tip[0] + 0.05, tip[1], top]
        self.sim.data.qpos[self.press_qpos] = 0.0
        self.sim.data.qvel[self.press_qvel] = 0.0
        self.surface_top = top
        self.sim.forward()

    # --- episode ------------------------------------------------------------------------------
    def _settle(self) -> None:
        """No settle: the episode starts from the initial joints."""

    def _episode_start(self) -> None:
        self._place_surface()
        self.core.arm.reset_goal()
        self._begin_episode()

    # --- actions ------------------------------------------------------------------------------
    def _controller_config(self) -> Any:
        return self.core.arm.config

    def _set_gains(self, a: np.ndarray) -> None:
        self.core.arm.set_goal(a)

    def _law_action(self, action: np.ndarray) -> np.ndarray:
        n = self.SPEC.n_adapted
        if self._accept_params():
            self._apply_params(action[:n])
        return np.concatenate([self._held, action[n:]])

    def _pre_step(self, action: np.ndarray) -> None:
        self.core.arm.state.reset_peak()

    def _substep_hook(self) -> None:
        self._set_reference()

    def _post_control_hook(self) -> None:
        self._log_sample(self._t)

"""SweepForceTracking on ManiSkill: press a spherical tip on a compliant surface with 3 N, then sweep 5 cm."""
from __future__ import annotations

from typing import Any, Dict

import numpy as np
import sapien
import torch
from mani_skill.utils.structs.types import SceneConfig

from vilc_tasks.maniskill.base import ManiSkillTask, register_task
from vilc_tasks.maniskill.robots import PandaSweepTip
from vilc_tasks.specs.sweep import (
    SweepForceTrackingParams,
    SweepTaskMixin,
)

#: the spring-mounted plate (``spring_surface.xml``): half sizes (m), mass (kg), principal inertia
#: (kg m^2), joint range of the vertical slide (m, positive up), stand half sizes (visual only)
PLATE_HALF = (0.15, 0.15, 0.005)
PLATE_MASS = 0.2
PLATE_INERTIA = (0.0015, 0.0015, 0.003)
PRESS_RANGE = (-0.05, 0.01)
STAND_HALF = (0.16, 0.16, 0.04)
#: contact skin of the plate: a 10 g layer on a stiff, damped slide (N/m, N s/m; travel in m) in
#: place of MuJoCo's soft tip-plate contact (solref 0.02 s, critically damped: about 10 N/mm
#: statically, about 20 N s/m at impact); with a rigid PhysX contact the tip's impact on the
#: light plate gives a one-substep 5-9 N force spike (robosuite: about 2 N)
SKIN_MASS = 0.01
SKIN_DRIVE = (1.0e4, 20.0)
SKIN_RANGE = (-0.01, 0.01)
#: the slide joint frame: its x axis (PhysX's prismatic axis) along world z
_X_TO_Z = sapien.Pose(q=[np.sqrt(0.5), 0.0, -np.sqrt(0.5), 0.0])
#: collision group-2 bit shared by the plate and the table: they never touch (on robosuite the
#: plate collides with the tip only)
_NO_TABLE_BIT = 27


@register_task(SweepForceTrackingParams)
class SweepForceTracking(SweepTaskMixin, ManiSkillTask):
    """**Task card - SweepForceTracking** (thesis ch. 9; ManiSkill / SAPIEN)

    The robosuite task's twin (:class:`vilc_tasks.robosuite.tasks.SweepForceTracking`): the
    Panda carries a rod with a 15 mm spherical tip (agent ``vilc_panda_sweep``) 5 mm above a flat
    compliant surface. Phase 1 (0 - ``contact_time`` s): establish contact and reach the desired
    force f_d = 3 N along z. Phase 2: sweep 5 cm along +x (smooth cubic profile: 2 cm/s on
    average, 3 cm/s at most) while tracking f_d and holding y and the orientation; then hold.

    **Surface**: a 0.3 x 0.3 x 0.01 m, 0.2 kg plate, gravity off (robosuite: ``gravcomp``), on
    a vertical prismatic joint of a fixed-base SAPIEN articulation; the joint drive (target 0 =
    rest height) is the spring-damper of stiffness ``surface_stiffness`` (N/m, default 1000) and
    damping ``surface_damping`` (N s/m, default 5): the normal force is k * deflection + d *
    deflection rate (``surface_deflection()`` is that joint's). The tip touches a 10 g contact
    skin on a stiff damped slide on the plate (1e4 N/m, 20 N s/m: MuJoCo's soft contact, about
    0.3 mm at 3 N; a rigid PhysX contact makes a one-substep force spike at impact), which
    collides with the robot only (not the table); tip-skin Coulomb friction ``friction`` (0.1;
    both materials set to it, PhysX averages). The scene runs PhysX's PGS solver (TGS biases
    the contact velocities, which offsets HFMC's force).

    **Controller** (``controller=``): ``"vic_force"`` (control mode ``vic_force``: VIC with the
    adaptive law on z, the z reference ``reference_depth`` (2 cm) below the resting surface;
    gamma_P = 1.5e-4 m^2 s, gamma_D = 5e-2 m^2/s; the action sets (gamma_P, gamma_D)
    log-uniformly over [1e-5, 1e-1] x [1e-3, 1]) or ``"hfmc"`` (control mode ``hfmc``, told the
    surface stiffness; K_lambda = 100 1/s^2, D_lambda = 20 1/s; the action sets them
    log-uniformly over [1, 2000] x [0.5, 200]). Registered as ``VILC-SweepForceTracking-v1``
    (VIC-force) and ``VILC-SweepForceTracking-HFMC-v1`` (``controller="hfmc"``).

    **Parameter mode** (``param_mode=``): ``"episode"`` holds the first action of the episode,
    ``"step"`` applies every action.

    **Sensing**: Gaussian noise of variance ``force_noise_var`` (0.015 N^2) on each sensed force
    component (controller and observation); metrics use the noise-free force.

    **Episode**: 5 s at 10 Hz (50 steps): 2 s contact, 2.5 s sweep, 0.5 s hold; physics at 500
    Hz. As on robosuite, the episode starts from the initial joints without the leveling settle.

    **Metrics**: ``force_mse`` (all, ``_phase1``, ``_phase2``; N^2), ``time_to_steady_state_s``
    (|F - f_d| within ``steady_band`` = 0.3 N from then on), ``overshoot_n``,
    ``steady_state_variance`` (N^2), ``mean_force_n``, ``motion_rmse_m`` (phase 2), from the
    per-substep log, as on robosuite. **Reward**: -force_tracking_cost. No success criterion.

    **Measured figures**: docs/measurements.md (SweepForceTracking): force MSE and time to
    steady state of both controllers beside robosuite's, the contact spike, the TGS bias, the
    speed.
    """

    AGENT = PandaSweepTip
    TASK_STATE = ("_params_fixed", "_held", "surface_top", "start_pos")

    # --- scene ----------------------------------------------------------------------------------
    def _scene_config(self) -> SceneConfig:
        # PGS: with TGS the velocities of the tip pressed on the plate carry a bias of about
        # +0.6 mm/s (position correction), which HFMC's force-rate estimate turns into a 0.2 N offset
        return SceneConfig(enable_tgs=False)

    def _load_objects(self, options: dict) -> None:
        mat = sapien.pysapien.physx.PhysxMaterial(self.friction, self.friction, 0.0)
        b = self.scene.create_articulation_builder()
        stand = b.create_link_builder()
        stand.set_name("surface_stand")
        stand.add_box_visual(pose=sapien.Pose(p=[0, 0, -0.05]), half_size=list(STAND_HALF),
                             material=sapien.render.RenderMaterial(base_color=[0.35, 0.35, 0.35, 1]))
        stand.set_mass_and_inertia(1.0, sapien.Pose(), [0.01, 0.01, 0.01])
        box = sapien.Pose(p=[0, 0, -PLATE_HALF[2]])
        plate = b.create_link_builder(stand)
        plate.set_name("surface_plate")
        plate.set_joint_name("surface_press")
        plate.set_joint_properties("prismatic", limits=[list(PRESS_RANGE)], pose_in_parent=_X_TO_Z,
                                   pose_in_child=_X_TO_Z)
        plate.add_box_visual(pose=box, half_size=list(PLATE_HALF),
                             material=sapien.render.RenderMaterial(base_color=[0.55, 0.7, 0.55, 1]))
        plate.set_mass_and_inertia(PLATE_MASS, box, list(PLATE_INERTIA))
        skin = b.create_link_builder(plate)
        skin.set_name("surface_skin")
        skin.set_joint_name("surface_skin")
        skin.set_joint_properties("prismatic", limits=[list(SKIN_RANGE)], pose_in_parent=_X_TO_Z,
                                  pose_in_child=_X_TO_Z)
        skin.add_box_collision(pose=box, half_size=list(PLATE_HALF), material=mat)
        skin.set_mass_and_inertia(SKIN_MASS, box, [SKIN_MASS * 1e-2] * 3)
        skin.collision_groups[2] |= 1 << _NO_TABLE_BIT
        b.initial_pose = sapien.Pose(p=[0.0, 0.0, 1.0])
        self.surface = b.build(name="spring_surface", fix_root_link=True)
        self.table.set_collision_group_bit(2, _NO_TABLE_BIT, 1)
        px = self.surface._objs[0]
        self._surface_px = px
        for link in px.get_links()[1:]:
            link.disable_gravity = True  # robosuite: gravcomp="1", the spring rests at 0
            link.linear_damping = 0.0
            link.angular_damping = 0.0
        press, contact = px.get_active_joints()
        for joint, k, d in ((press, self.surface_stiffness, self.surface_damping), (contact, *SKIN_DRIVE)):
            joint.set_drive_properties(k, d, mode="force")
            joint.set_drive_target(0.0)
            joint.set_friction(0.0)
            joint.set_armature(np.zeros(1, dtype=np.float32))
        # the tip's material: friction ``friction`` with the plate (PhysX averages the two)
        tip = self.agent.robot.links_map["vilc_sweep_tip"]._objs[0]
        shapes = tip.get_collision_shapes()
        for shape in shapes:
            shape.set_physical_material(mat)
        self.tip_radius = float(shapes[0].radius)

    def _init_objects(self, options: dict) -> None:
        self._surface_px.set_qpos(np.zeros(2, dtype=np.float32))
        self._surface_px.set_qvel(np.zeros(2, dtype=np.float32))

    def surface_deflection(self) -> float:
        """How far the surface is pressed in (m, positive down)."""
        return -float(self._surface_px.get_qpos()[0])

    def surface_rate(self) -> float:
        """Deflection rate (m/s, positive pressing in)."""
        return -float(self._surface_px.get_qvel()[0])

    def _place_surface(self) -> None:
        """Put the resting surface top ``approach_gap`` below the tip's lowest point."""
        tip = self.core.arm.state.pos
        top = tip[2] - self.tip_radius - self.approach_gap
        self._surface_px.set_root_pose(sapien.Pose(p=[tip[0] + 0.05, tip[1], top]))
        self._init_objects({})
        self.surface_top = float(top)

    def _settle(self) -> None:
        # robosuite's task starts from the initial joints without the leveling settle: hold the
        # start pose instead (with HFMC a settle would press down)
        self.core.take_home()

    def _episode_start(self) -> None:
        self.core.arm.reset()  # robosuite's reset_goal at the initial joints: hold the pose, initial gains
        self._place_surface()
        self._begin_episode()

    # --- state ----------------------------------------------------------------------------------
    def task_snapshot(self) -> Dict[str, np.ndarray]:
        """The base's plus the held gains, the surface height and the length of the per-substep
        log (restoring drops the samples logged after the snapshot; a fresh env's log stays as it is)."""
        snap = super().task_snapshot()
        snap["log_len"] = np.array(float(len(self._log["t"])))
        return snap

    def restore_task(self, snap: Dict[str, np.ndarray]) -> None:
        super().restore_task(snap)
        n = int(round(float(snap["log_len"])))
        for samples in self._log.values():
            del samples[n:]

    # --- actions --------------------------------------------------------------------------------
    def _controller_config(self) -> Any:
        return self.core.arm.ctrl.config

    def _set_gains(self, a: np.ndarray) -> None:
        self.core.arm.set_action(a)

    def _law_action(self, action: np.ndarray) -> np.ndarray:
        a = np.array(action, dtype=np.float32)
        n = self.SPEC.n_adapted
        if self._accept_params():
            self._held = a[:n].astype(float)
        else:
            a[:n] = self._held  # "episode" mode: the first action's gains stay
        return a

    def _substep_hook(self) -> None:
        # the controller has just sensed and acted with the reference of time _t; log as robosuite
        # does (time _t + dt), then set the reference of the next substep
        t = self._t + 1.0 / self.sim_freq
        self._log_sample(t)
        self._set_reference(t)

    # --- reward -------------------------------------------------------------------------------
    def compute_dense_reward(self, obs: Any, action: Any, info: dict) -> torch.Tensor:
        return torch.tensor([self.reward()], dtype=torch.float32)


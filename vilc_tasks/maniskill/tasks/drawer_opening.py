"""DrawerOpening on ManiSkill: pull a drawer open 15 cm along -x."""
from __future__ import annotations

from typing import Any

import numpy as np
import sapien
import torch

from vilc_tasks.maniskill.base import ManiSkillTask, register_task
from vilc_tasks.specs.base import TABLE_TOP
from vilc_tasks.specs.drawer import APPROACH_OFFSET, CABINET_X, INSIDE_OFFSET, DrawerOpeningParams, DrawerTaskMixin

#: the drawer of ``drawer.xml``: slider origin above the cabinet origin (m), travel (m), mass
#: (kg), principal inertia (kg m^2), slide armature (kg)
SLIDER_Z = 0.08
SLIDE_RANGE = (0.0, 0.25)
DRAWER_MASS = 2.0
DRAWER_INERTIA = (0.02, 0.02, 0.02)
SLIDE_ARMATURE = 0.5
#: cabinet boxes (name, centre, half sizes; m, cabinet frame)
CABINET_BOXES = (
    ("cabinet_top", (0.0, 0.0, 0.16), (0.15, 0.16, 0.01)),
    ("cabinet_bottom", (0.0, 0.0, 0.01), (0.15, 0.16, 0.01)),
    ("cabinet_left", (0.0, 0.15, 0.085), (0.15, 0.01, 0.065)),
    ("cabinet_right", (0.0, -0.15, 0.085), (0.15, 0.01, 0.065)),
    ("cabinet_back", (0.14, 0.0, 0.085), (0.01, 0.14, 0.065)),
)
#: drawer parts (slider frame, x towards the back of the cabinet): the front, the handle bar
#: (capsule along y: centre, radius, half length) and its two posts; the floor is visual only
FRONT = ((-0.15, 0.0, 0.0), (0.01, 0.135, 0.055))
FLOOR = ((0.0, 0.0, -0.05), (0.14, 0.13, 0.005))
HANDLE_BAR = ((-0.2, 0.0, 0.02), 0.008, 0.06)
HANDLE_POSTS = (((-0.18, 0.06, 0.02), (0.02, 0.006, 0.006)), ((-0.18, -0.06, 0.02), (0.02, 0.006, 0.006)))
HANDLE_SITE = np.array([-0.2, 0.0, 0.02])
HANDLE_FRICTION = 0.3
#: damping of the drive that realises the slide's dry friction (N s/m): the drive holds the
#: velocity at 0 with a force limited to the friction force, i.e. Coulomb friction with stiction
STICTION_DAMPING = 1.0e6
#: collision group-2 bit shared by the cabinet and the table (the fixed cabinet stands on it)
_NO_TABLE_BIT = 28
_FLIP_X = sapien.Pose(q=[0.0, 0.0, 0.0, 1.0])  # joint frame: x axis (PhysX's slide axis) along world -x
_Y_AXIS = sapien.Pose(q=[np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)])  # capsule axis (local x) along y

_WOOD = [0.55, 0.4, 0.3, 1.0]
_DRAWER = [0.75, 0.6, 0.45, 1.0]
_HANDLE = [0.2, 0.2, 0.2, 1.0]


def _color(rgba: Any) -> sapien.render.RenderMaterial:
    return sapien.render.RenderMaterial(base_color=list(rgba))


@register_task(DrawerOpeningParams)
class DrawerOpening(DrawerTaskMixin, ManiSkillTask):
    """**Task card - DrawerOpening** (thesis ch. 11 task e; ManiSkill / SAPIEN)

    The robosuite task's twin (:class:`vilc_tasks.robosuite.tasks.DrawerOpening`): the closed
    Panda fingers hang inside a U-shaped drawer handle. At ``t_command`` the end-effector
    reference moves ``distance`` (0.15 m) towards the robot over ``ramp_time`` s. The drawer
    only follows if K_x is high enough to overcome its inertia and friction.

    **Drawer**: a fixed-base SAPIEN articulation (cabinet at x = 0.15 m on the table) with one
    prismatic joint along -x, travel [0, 0.25] m; drawer 2 kg (inertia 0.02 kg m^2), slide
    armature 0.5 kg, viscous damping ``damping`` (10 N s/m, a joint force every physics substep)
    and dry friction (robosuite's ``frictionloss``: the joint drive with velocity target 0, a
    very large damping and its force limited to the friction force, so the drawer sticks below
    it); handle bar a capsule (r 8 mm, friction 0.3) 4 cm proud of the front on two posts.

    **Adapted stiffness**: K_x in [20, 2000] N/m; K_y = K_z = 1000 N/m (control mode ``vic``).

    **Randomisation**: slide friction ~ U(``friction_range``) N from the task's generator.

    **Start**: the fingers close; the settle moves the TCP 12 cm above the gap between the
    handle bar and the drawer front, then into the gap at the bar's height (robosuite: 0.8 s
    and 0.6 s; here 0.6 s and 0.6 s); the drawer is then reset closed.

    **Success**: the drawer ends at least ``distance`` - 0.01 m open. **Metrics**: the core's
    impedance statistics, ``opening_m``, ``success``. **Episode**: 5 s at 10 Hz (50 steps).

    **Measured figures**: docs/measurements.md (DrawerOpening): final openings against K_x
    beside robosuite's, the success margin, the speed.
    """

    GRIPPER_COMMAND = 1.0
    TASK_STATE = ("slide_friction", "start_pos")

    def _configure(self) -> None:
        super()._configure()
        self.slide_friction = self.friction_range[0]

    # --- scene ----------------------------------------------------------------------------------
    def _load_objects(self, options: dict) -> None:
        b = self.scene.create_articulation_builder()
        cabinet = b.create_link_builder()
        cabinet.set_name("cabinet")
        for name, pos, half in CABINET_BOXES:
            pose = sapien.Pose(p=list(pos))
            cabinet.add_box_collision(pose=pose, half_size=list(half))
            cabinet.add_box_visual(pose=pose, half_size=list(half), material=_color(_WOOD), name=name)
        cabinet.collision_groups[2] |= 1 << _NO_TABLE_BIT
        drawer = b.create_link_builder(cabinet)
        drawer.set_name("drawer")
        drawer.set_joint_name("drawer_slide")
        drawer.set_joint_properties("prismatic", limits=[list(SLIDE_RANGE)],
                                    pose_in_parent=sapien.Pose(p=[0.0, 0.0, SLIDER_Z], q=list(_FLIP_X.q)),
                                    pose_in_child=_FLIP_X)
        front = sapien.Pose(p=list(FRONT[0]))
        drawer.add_box_collision(pose=front, half_size=list(FRONT[1]))
        drawer.add_box_visual(pose=front, half_size=list(FRONT[1]), material=_color(_DRAWER))
        drawer.add_box_visual(pose=sapien.Pose(p=list(FLOOR[0])), half_size=list(FLOOR[1]), material=_color(_DRAWER))
        handle_mat = sapien.pysapien.physx.PhysxMaterial(HANDLE_FRICTION, HANDLE_FRICTION, 0.0)
        bar = sapien.Pose(p=list(HANDLE_BAR[0]), q=list(_Y_AXIS.q))
        drawer.add_capsule_collision(pose=bar, radius=HANDLE_BAR[1], half_length=HANDLE_BAR[2], material=handle_mat)
        drawer.add_capsule_visual(pose=bar, radius=HANDLE_BAR[1], half_length=HANDLE_BAR[2], material=_color(_HANDLE))
        for pos, half in HANDLE_POSTS:
            post = sapien.Pose(p=list(pos))
            drawer.add_box_collision(pose=post, half_size=list(half), material=handle_mat)
            drawer.add_box_visual(pose=post, half_size=list(half), material=_color(_HANDLE))
        drawer.set_mass_and_inertia(DRAWER_MASS, sapien.Pose(), list(DRAWER_INERTIA))
        b.initial_pose = sapien.Pose(p=[CABINET_X, 0.0, TABLE_TOP])
        self.cabinet = b.build(name="cabinet", fix_root_link=True)
        self.table.set_collision_group_bit(2, _NO_TABLE_BIT, 1)
        px = self.cabinet._objs[0]
        self._drawer_px = px
        self._drawer_link = px.get_links()[1]
        self._slide = px.get_active_joints()[0]
        self._slide.set_armature(np.array([SLIDE_ARMATURE], dtype=np.float32))
        self._slide.set_friction(0.0)
        self._set_slide_friction(self.slide_friction)

    def _set_slide_friction(self, friction: float) -> None:
        """Dry friction (N) of the slide: a velocity drive to 0 whose force is limited to it."""
        self.slide_friction = float(friction)
        self._slide.set_drive_properties(0.0, STICTION_DAMPING, force_limit=self.slide_friction, mode="force")
        self._slide.set_drive_velocity_target(0.0)
        self._slide.set_drive_target(0.0)

    def _restore_task_objects(self) -> None:
        self._set_slide_friction(self.slide_friction)

    def _reset_drawer(self) -> None:
        self._drawer_px.set_qpos(np.zeros(1, dtype=np.float32))
        self._drawer_px.set_qvel(np.zeros(1, dtype=np.float32))

    def _init_objects(self, options: dict) -> None:
        self._set_slide_friction(self.core.rng.uniform(*self.friction_range))
        self._reset_drawer()
        gripper = self.agent.controller.controllers["gripper"]
        gripper.reset()  # targets from the current (open) fingers, then closed
        gripper.set_action(torch.tensor([[-self.GRIPPER_COMMAND]], dtype=torch.float32))  # closed

    def handle_pos(self) -> np.ndarray:
        """World position of the handle bar's centre (m)."""
        return np.asarray((self._drawer_link.entity_pose * sapien.Pose(p=list(HANDLE_SITE))).p, dtype=float)

    def _inside(self) -> np.ndarray:
        """Fingertips between the handle bar and the drawer front, at the bar's height (drawer closed)."""
        frame = sapien.Pose(p=[CABINET_X, 0.0, TABLE_TOP + SLIDER_Z])
        return np.asarray((frame * sapien.Pose(p=list(HANDLE_SITE))).p, dtype=float) + INSIDE_OFFSET

    def settle_target(self) -> np.ndarray:
        return self._inside() + APPROACH_OFFSET

    def _episode_start(self) -> None:
        core = self.core
        core.settle(0.6, target=self._inside())
        self._reset_drawer()
        self.start_pos = core.home_pos.copy()

    # --- stepping -------------------------------------------------------------------------------
    def _substep_hook(self) -> None:
        # the controller has acted for time _t: set the reference of the next substep (robosuite
        # sets the reference of time t before the control of that substep)
        self._set_pull_reference(self._t + 1.0 / self.sim_freq)
        # viscous slide damping (the drive is the dry friction); PhysX clears joint forces every step
        v = float(self._drawer_px.get_qvel()[0])
        self._drawer_px.set_qf(np.array([-self.damping * v], dtype=np.float32))

    def opening(self) -> float:
        """How far the drawer is open (m)."""
        return float(self._drawer_px.get_qpos()[0])

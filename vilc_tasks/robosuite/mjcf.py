"""Custom robosuite models: the cup and sweep-tip end-effectors, the drawer cabinet and the
spring-mounted surface (assets under vilc_tasks/assets)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from robosuite.models.grippers import GRIPPER_MAPPING
from robosuite.models.grippers.gripper_model import GripperModel
from robosuite.models.objects import MujocoXMLObject

ASSETS = Path(__file__).resolve().parent.parent / "assets"


class RigidTool(GripperModel):
    """An end-effector tool without actuated joints (dof 0), loaded from ``assets/grippers/<XML>``."""

    XML = ""

    def __init__(self, idn: int | str = 0) -> None:
        super().__init__(str(ASSETS / "grippers" / self.XML), idn=idn)

    def format_action(self, action: np.ndarray) -> np.ndarray:
        return action

    @property
    def init_qpos(self) -> None:
        return None


class CupGripper(RigidTool):
    """Cup on an L-bracket, 0.2 m beside the flange; no actuated joints (dof 0).

    The end-effector site ``grip_site`` sits at the centre of the cup floor, so
    the impedance holds the cup and the sensed wrench is about that point.
    Usable as ``gripper_types="CupGripper"`` in any robosuite env after ``import vilc_tasks``.
    """

    XML = "cup_gripper.xml"

    @property
    def _important_geoms(self) -> dict:
        return {"cup": ["cup_bottom", "cup_wall_px", "cup_wall_nx", "cup_wall_py", "cup_wall_ny"]}


GRIPPER_MAPPING.setdefault("CupGripper", CupGripper)


class SweepTipGripper(RigidTool):
    """Rod with a 15 mm spherical tip 0.12 m out of the flange; no actuated joints (dof 0).

    ``grip_site`` is the sphere's centre. The sphere geom ``tip`` collides only through
    explicit contact pairs (contype/conaffinity 0), so a task decides what it touches and
    with which contact stiffness. Usable as ``gripper_types="SweepTipGripper"``.
    """

    XML = "sweep_tip.xml"

    @property
    def _important_geoms(self) -> dict:
        return {"tip": ["tip"]}


GRIPPER_MAPPING.setdefault("SweepTipGripper", SweepTipGripper)


def set_joint_attributes(obj: MujocoXMLObject, suffix: str, **attributes: float) -> None:
    """Set MJCF ``attributes`` (e.g. ``damping=10.0``) on ``obj``'s joint whose name ends with ``suffix``."""
    joint = next(j for j in obj.worldbody.iter("joint") if j.get("name", "").endswith(suffix))
    for key, value in attributes.items():
        joint.set(key, str(value))


class DrawerObject(MujocoXMLObject):
    """Cabinet with a drawer on a damped slide with dry friction and a U-shaped handle.

    Args:
        name: object name prefix.
        damping: slide damping (N s/m).
        friction: slide dry friction (N).
    """

    def __init__(self, name: str, damping: float = 10.0, friction: float = 8.0) -> None:
        super().__init__(str(ASSETS / "objects" / "drawer.xml"), name=name, joints=None, obj_type="all",
                         duplicate_collision_geoms=True)
        set_joint_attributes(self, "slide", damping=damping, frictionloss=friction)


class SpringSurfaceObject(MujocoXMLObject):
    """Flat plate (0.3 x 0.3 m) on a vertical spring-damper slide ``press``: a compliant surface
    whose normal force is exactly ``stiffness * deflection + damping * rate``.

    The plate is gravity-compensated (the spring rests at zero deflection); its top face is
    the object's origin. It collides only through explicit contact pairs.

    Args:
        name: object name prefix.
        stiffness: spring stiffness (N/m).
        damping: spring damping (N s/m).
    """

    def __init__(self, name: str, stiffness: float = 1000.0, damping: float = 5.0) -> None:
        super().__init__(str(ASSETS / "objects" / "spring_surface.xml"), name=name, joints=None, obj_type="all",
                         duplicate_collision_geoms=False)
        set_joint_attributes(self, "press", stiffness=stiffness, damping=damping)

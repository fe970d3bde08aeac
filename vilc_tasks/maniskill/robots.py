"""The Panda agents with our control modes ``"vic"``, ``"vic_force"`` and ``"hfmc"``.

* ManiSkill's own Panda agents (:data:`VILC_AGENTS`): every agent class ManiSkill registers
  whose arm is the 7-joint Panda ending in ``panda_hand_tcp`` (:func:`panda_agent_classes`; in
  ManiSkill 3.0.1 ``panda``, ``panda_wristcam`` and ``panda_stick``) is re-registered under its
  own uid as a subclass that keeps every original control mode (``pd_joint_pos``,
  ``pd_ee_delta_pose``, ...) unchanged and adds ours (:func:`with_vilc_modes`), so ManiSkill's
  own tasks take ``control_mode="vic"`` after ``import vilc_tasks`` whichever Panda they
  default to. Our modes drive the arm by torque (gravity compensated by the law, not by
  switching gravity off) and, where the agent has fingers, the fingers with the agent's own
  ``pd_joint_pos`` gripper controller: action = [arm part, gripper (1)]; ``panda_stick`` has no
  gripper, so there the action is the arm part alone. ``floating_panda_gripper`` (the hand
  without the arm) is left out: our modes control an arm.
* ``"vilc_panda_cup"`` / ``"vilc_panda_sweep"``: the Panda with the cup or the sweep tip
  instead of the hand's fingers (:mod:`vilc_tasks.maniskill.urdf`); 7 joints, arm modes only
  (ours and ``pd_ee_delta_pose``).

The arm part of a mode is ``[pose increment (6, "delta" reference), law parameters]``
normalised in [-1, 1]; the defaults are the shipped configs (``controllers/configs/*.json``).
Tasks pass their own law fields through :func:`task_agent`.

State: the agents add our controller's state (law, readings, cached model, torques;
:meth:`~vilc_tasks.maniskill.controllers.VILCController.get_vilc_state`) to
``get_controller_state()`` under the part's uid, which ManiSkill's ``env.get_state_dict()``
stores as ``"controller"``; ``set_controller_state()`` restores it. ManiSkill 3.0.1's
``BaseEnv.set_state_dict`` does not call it: our tasks do
(:meth:`vilc_tasks.maniskill.base.ManiSkillTask.set_state_dict`); in ManiSkill's own tasks
call ``env.agent.set_controller_state(state["controller"])`` after ``env.set_state_dict(state)``.
The controller's observation (``get_proprioception``) is unchanged.
"""
from __future__ import annotations

from copy import deepcopy
from typing import Any, Dict, Iterator, Optional, Tuple

import mani_skill.agents.robots  # noqa: F401  (registers ManiSkill's agents)
import numpy as np
import sapien
from mani_skill.agents.base_agent import Keyframe
from mani_skill.agents.controllers import PDEEPoseControllerConfig
from mani_skill.agents.registration import REGISTERED_AGENTS, register_agent
from mani_skill.agents.robots.panda.panda import Panda as ManiSkillPanda

from vilc_tasks.controllers import controller_names, law_settings
from vilc_tasks.maniskill.controllers import VILCController, VILCControllerConfig
from vilc_tasks.maniskill.urdf import panda_urdf

#: our control modes (ManiSkill ``control_mode`` names)
VILC_MODES = controller_names()
REST_QPOS = np.array([0.0, np.pi / 8, 0.0, -np.pi * 5 / 8, 0.0, np.pi * 3 / 4, np.pi / 4])
#: the arm our laws control: the Panda's 7 joints, the TCP link, the link whose incoming joint
#: force is the wrist reading
PANDA_ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
PANDA_EE_LINK = "panda_hand_tcp"
PANDA_SENSOR_LINK = "panda_hand"


class _VILCModes:
    """Adds our modes to an agent's ``_controller_configs``; ``VILC_OVERRIDES`` maps a mode to
    extra law fields (set per task by :func:`task_agent`)."""

    VILC_OVERRIDES: Dict[str, Dict[str, Any]] = {}
    arm_joint_names: list
    ee_link_name: str

    def _vilc_configs(self, gripper: Optional[Any]) -> Dict[str, Any]:
        modes = {}
        for mode in VILC_MODES:
            kind, settings = law_settings(mode, **self.VILC_OVERRIDES.get(mode, {}))
            arm = VILCControllerConfig(list(self.arm_joint_names), law=kind, settings=settings,
                                       ee_link=self.ee_link_name, sensor_link=PANDA_SENSOR_LINK)
            cfg: Dict[str, Any] = dict(arm=arm, balance_passive_force=False)
            if gripper is not None:
                cfg["gripper"] = deepcopy(gripper)
            modes[mode] = cfg
        return modes

    # --- state -----------------------------------------------------------------------------------
    def _vilc_parts(self) -> Iterator[Tuple[str, VILCController]]:
        ctrl = self.controller
        parts = ctrl.controllers if hasattr(ctrl, "controllers") else {"arm": ctrl}
        for uid, part in parts.items():
            if isinstance(part, VILCController):
                yield uid, part

    def get_controller_state(self) -> Dict[str, Any]:
        """ManiSkill's controller state plus ours (:meth:`VILCController.get_vilc_state`) under
        the part's uid (``"arm"``)."""
        state = super().get_controller_state()
        for uid, part in self._vilc_parts():
            state[uid] = part.get_vilc_state()
        return state

    def set_controller_state(self, state: Any) -> None:
        """Take back :meth:`get_controller_state`; a part missing from ``state`` keeps its state."""
        super().set_controller_state(state)
        for uid, part in self._vilc_parts():
            if state and state.get(uid):
                part.set_vilc_state(state[uid])


class _AddedVILCModes(_VILCModes):
    """Mixin over a ManiSkill Panda agent class: every original control mode plus ours, with the
    agent's own gripper controller (that of ``pd_joint_pos``) where it has one."""

    @property
    def _controller_configs(self) -> Dict[str, Any]:
        configs = super()._controller_configs
        configs.update(self._vilc_configs(gripper=configs.get("pd_joint_pos", {}).get("gripper")))
        return configs


def with_vilc_modes(base: type) -> type:
    """The agent class ``base`` (a Panda arm agent, same uid) with our control modes added."""
    return type(base.__name__, (_AddedVILCModes, base), {
        "__module__": __name__, "__qualname__": base.__name__,
        "__doc__": f"ManiSkill's ``{base.uid}`` agent plus the control modes ``vic``, ``vic_force`` and ``hfmc``."})


def is_panda_arm(cls: type) -> bool:
    """Whether an agent class is ManiSkill's 7-joint Panda arm controlled at ``panda_hand_tcp``."""
    return (tuple(getattr(cls, "arm_joint_names", None) or ()) == PANDA_ARM_JOINTS
            and getattr(cls, "ee_link_name", None) == PANDA_EE_LINK)


def panda_agent_classes() -> Dict[str, type]:
    """ManiSkill's own registered Panda arm agents (:func:`is_panda_arm`), by uid."""
    out = {}
    for uid, spec in REGISTERED_AGENTS.items():
        cls = spec.agent_cls
        if issubclass(cls, _VILCModes):  # already ours: the ManiSkill class it extends
            cls = next(b for b in cls.__mro__[1:] if not issubclass(b, _VILCModes))
        if cls.__module__.startswith("mani_skill.") and is_panda_arm(cls):
            out[uid] = cls
    return out


#: uid -> ManiSkill's Panda agent class with our modes (registered under that uid)
VILC_AGENTS: Dict[str, type] = {uid: with_vilc_modes(cls) for uid, cls in panda_agent_classes().items()}
globals().update({cls.__name__: cls for cls in VILC_AGENTS.values()})  # importable by name (pickling)
#: ManiSkill's ``panda`` with our modes (the agent of our tasks with fingers)
Panda = VILC_AGENTS["panda"]


class _ToolPanda(_VILCModes, ManiSkillPanda):
    """A Panda whose fingers are replaced by a rigid tool: 7 joints, arm-only modes."""

    TOOL = "cup"
    keyframes = dict(rest=Keyframe(qpos=REST_QPOS.copy(), pose=sapien.Pose()))
    gripper_joint_names: list = []

    @property
    def urdf_path(self) -> str:  # generated on first use
        return panda_urdf(self.TOOL)

    @property
    def _controller_configs(self) -> Dict[str, Any]:
        configs = self._vilc_configs(gripper=None)
        configs["pd_ee_delta_pose"] = dict(arm=PDEEPoseControllerConfig(
            joint_names=self.arm_joint_names, pos_lower=-0.1, pos_upper=0.1, rot_lower=-0.1, rot_upper=0.1,
            stiffness=self.arm_stiffness, damping=self.arm_damping, force_limit=self.arm_force_limit,
            ee_link=self.ee_link_name, urdf_path=self.urdf_path))
        return configs

    def _after_init(self) -> None:
        self.tcp = self.robot.links_map[self.ee_link_name]


class PandaCup(_ToolPanda):
    """Panda carrying the cup (:data:`vilc_tasks.maniskill.urdf.TOOLS` ``"cup"``); TCP at the cup floor."""

    uid = "vilc_panda_cup"
    TOOL = "cup"
    urdf_config = dict(_materials=dict(cup=dict(static_friction=0.8, dynamic_friction=0.8, restitution=0.0)),
                       link=dict(vilc_cup=dict(material="cup")))


class PandaSweepTip(_ToolPanda):
    """Panda carrying the sweep rod; TCP at the centre of its 15 mm tip sphere."""

    uid = "vilc_panda_sweep"
    TOOL = "sweep_tip"


def _register() -> None:
    from mani_skill import logger as log

    level = log.level
    log.setLevel(40)  # ERROR  # the overrides are intended: every original mode is kept
    try:
        for cls in VILC_AGENTS.values():
            register_agent(override=True)(cls)
    finally:
        log.setLevel(level)
    register_agent()(PandaCup)
    register_agent()(PandaSweepTip)


_register()

_TASK_AGENTS: Dict[tuple, type] = {}


def task_agent(base: type, overrides: Dict[str, Dict[str, Any]]) -> type:
    """An agent class like ``base`` whose modes use extra law fields ``overrides``
    (mode -> fields, e.g. ``{"vic": {"adapted_dofs": ["z"], "reference": "task"}}``); the
    fields are validated here. Classes are cached per (base, overrides)."""
    for mode, fields in overrides.items():
        if mode not in VILC_MODES:
            raise ValueError(f"unknown control mode {mode!r}; our modes are {list(VILC_MODES)}")
        law_settings(mode, **fields)
    key = (base, repr(sorted((m, sorted(f.items())) for m, f in overrides.items())))
    if key not in _TASK_AGENTS:
        _TASK_AGENTS[key] = type(base.__name__, (base,), {"VILC_OVERRIDES": deepcopy(overrides)})
    return _TASK_AGENTS[key]

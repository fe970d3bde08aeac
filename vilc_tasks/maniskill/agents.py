"""The Panda agents with our control modes ``"vic"``, ``"vic_force"`` and ``"hfmc"``.

* ``"panda"``: ManiSkill's own Panda, re-registered as a subclass that keeps every original
  control mode (``pd_joint_pos``, ``pd_ee_delta_pose``, ...) unchanged and adds ours, so
  ManiSkill's own tasks take ``control_mode="vic"`` after ``import vilc_tasks``. Our modes
  drive the arm by torque (gravity compensated by the law, not by switching gravity off) and
  the fingers with ManiSkill's mimic PD controller: action = [arm part, gripper (1)].
* ``"vilc_panda_cup"`` / ``"vilc_panda_sweep"``: the Panda with the cup or the sweep tip
  instead of the hand's fingers (:mod:`vilc_tasks.maniskill.urdf`); 7 joints, arm modes only
  (ours and ``pd_ee_delta_pose``).

The arm part of a mode is ``[pose increment (6, "delta" reference), law parameters]``
normalised in [-1, 1]; the defaults are the shipped configs (``controllers/configs/*.json``).
Tasks pass their own law fields through :func:`task_agent`.
"""
from __future__ import annotations

from copy import deepcopy
from typing import Any, Dict, Optional

import numpy as np
import sapien
from mani_skill.agents.base_agent import Keyframe
from mani_skill.agents.controllers import PDEEPoseControllerConfig
from mani_skill.agents.registration import register_agent
from mani_skill.agents.robots.panda.panda import Panda as ManiSkillPanda

from vilc_tasks.controllers import CONFIG_NAMES, law_settings
from vilc_tasks.maniskill.controllers import VILCControllerConfig
from vilc_tasks.maniskill.urdf import panda_urdf

#: our control modes (ManiSkill ``control_mode`` names)
VILC_MODES = tuple(CONFIG_NAMES)
REST_QPOS = np.array([0.0, np.pi / 8, 0.0, -np.pi * 5 / 8, 0.0, np.pi * 3 / 4, np.pi / 4])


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
                                       ee_link=self.ee_link_name, sensor_link="panda_hand")
            cfg: Dict[str, Any] = dict(arm=arm, balance_passive_force=False)
            if gripper is not None:
                cfg["gripper"] = deepcopy(gripper)
            modes[mode] = cfg
        return modes


class Panda(_VILCModes, ManiSkillPanda):
    """ManiSkill's Panda plus the control modes ``vic``, ``vic_force`` and ``hfmc``."""

    @property
    def _controller_configs(self) -> Dict[str, Any]:
        configs = super()._controller_configs
        configs.update(self._vilc_configs(gripper=configs["pd_joint_pos"]["gripper"]))
        return configs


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
    log.setLevel(40)  # ERROR  # the override of "panda" is intended: every original mode is kept
    try:
        register_agent(override=True)(Panda)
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

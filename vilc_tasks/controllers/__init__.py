"""Backend-neutral control laws (VIC, adaptive VIC, HFMC, energy tank) and their configs.

``load_config(name, robot="Panda", **overrides)`` returns a composite
controller config for ``robosuite.make(..., controller_configs=...)``; the
shipped JSON files under ``configs/`` also load by path through robosuite's
``load_composite_controller_config(controller=path)``.
"""
from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any, Dict

from vilc_tasks.controllers.config import (
    CONFIG_CLASSES,
    CONFIG_DIR,
    ConfigError,
    HFMCConfig,
    TankConfig,
    VICConfig,
    VICForceConfig,
)

CONFIG_NAMES = {"vic": "VIC", "vic_force": "VIC_FORCE", "hfmc": "HFMC"}
# robots robosuite ships whose gripper mounts the default parallel-jaw controller
SINGLE_ARM_ROBOTS = ("Panda", "Sawyer", "UR5e", "IIWA", "Kinova3", "Jaco")


def check_robot(robot: Any) -> str:
    """``robot`` if it is a robot the controllers and tasks support, else :class:`ConfigError`
    (a ``ValueError``) naming the supported ones. Only single-arm, fixed-base robots with one
    "right" arm part are supported: robosuite's two-arm robots (Baxter), mobile bases and
    humanoids (GR1) are not."""
    if not isinstance(robot, str) or robot not in SINGLE_ARM_ROBOTS:
        raise ConfigError(
            f"robot {robot!r} is not supported; supported robots are {list(SINGLE_ARM_ROBOTS)} "
            "(single-arm, fixed-base robosuite robots with their default gripper; two-arm, mobile and "
            "humanoid robots are not)"
        )
    return robot


def config_path(name: str) -> Path:
    """Path of the shipped JSON file for controller ``name`` ("vic", "vic_force", "hfmc")."""
    if name not in CONFIG_NAMES:
        raise ConfigError(f"unknown controller config {name!r}; valid names are {sorted(CONFIG_NAMES)}")
    return CONFIG_DIR / f"{name}.json"


def law_settings(name: str, **overrides: Any) -> tuple[str, Dict[str, Any]]:
    """The arm law of a shipped config, validated: ``(type, fields)`` with type "VIC",
    "VIC_FORCE" or "HFMC" and the fields of its config dataclass (JSON-serialisable).

    Args:
        name: "vic", "vic_force" or "hfmc".
        overrides: fields of the config dataclass; an unknown field raises :class:`ConfigError`.
    """
    with open(config_path(name)) as f:
        raw = json.load(f)
    part = copy.deepcopy(raw["body_parts"]["arms"]["right"])
    part.update(overrides)
    kind = part["type"]
    settings = {k: v for k, v in part.items() if k not in ("type", "gripper")}
    return kind, _jsonable(CONFIG_CLASSES[kind].from_dict(settings).to_dict())


def load_config(name: str, robot: str = "Panda", **overrides: Any) -> Dict[str, Any]:
    """Composite controller config dict for robosuite, with the arm part validated.

    Args:
        name: "vic", "vic_force" or "hfmc".
        robot: robosuite robot name, one of :data:`SINGLE_ARM_ROBOTS` (single-arm robots use the
            "right" arm part); any other raises :class:`ConfigError` (a ``ValueError``).
        overrides: fields of the arm's config dataclass (e.g. ``stiffness_max=1500``,
            ``reference="task"``); an unknown field raises :class:`ConfigError`.
    Returns:
        {"type": "VILC", "body_parts": {"right": {...}}} as robosuite's loader returns it.
    """
    check_robot(robot)
    kind, settings = law_settings(name, **overrides)
    with open(config_path(name)) as f:
        raw = json.load(f)
    gripper = raw["body_parts"]["arms"]["right"].get("gripper", {"type": "GRIP"})
    part = {"type": kind, **settings, "gripper": gripper}
    return {"type": raw["type"], "body_parts": {"right": part}}


def _jsonable(d: Dict[str, Any]) -> Dict[str, Any]:
    return json.loads(json.dumps(d))


__all__ = [
    "CONFIG_NAMES", "SINGLE_ARM_ROBOTS", "ConfigError", "HFMCConfig", "TankConfig", "VICConfig",
    "VICForceConfig", "check_robot", "config_path", "law_settings", "load_config",
]

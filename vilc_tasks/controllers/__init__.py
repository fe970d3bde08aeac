"""Backend-neutral control laws (VIC, adaptive VIC, HFMC, energy tank) and their configs.

The controllers are declared once, in :data:`~vilc_tasks.controllers.registry.CONTROLLERS`
(name -> config class, JSON defaults, law, robosuite part).

``load_config(name, robot="Panda", **overrides)`` returns a composite
controller config for ``robosuite.make(..., controller_configs=...)``; the
shipped JSON files under ``configs/`` also load by path through robosuite's
``load_composite_controller_config(controller=path)``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Dict

from vilc_tasks.controllers.config import (
    CONFIG_DIR,
    ConfigError,
    HFMCConfig,
    LawConfig,
    TankConfig,
    VICConfig,
    VICForceConfig,
)
from vilc_tasks.controllers.registry import CONTROLLERS, ControllerEntry, controller, controller_names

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
    return controller(name).json_path


def law_settings(name: str, **overrides: Any) -> tuple[str, Dict[str, Any]]:
    """The arm law of a shipped config, validated: ``(type, fields)`` with type "VIC",
    "VIC_FORCE" or "HFMC" and the fields of its config dataclass (JSON-serialisable).

    Args:
        name: "vic", "vic_force" or "hfmc".
        overrides: fields of the config dataclass; an unknown field raises :class:`ConfigError`.
    """
    return controller(name).settings(**overrides)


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
    entry = controller(name)
    kind, settings = entry.settings(**overrides)
    raw = entry.json_defaults()
    gripper = raw["body_parts"]["arms"]["right"].get("gripper", {"type": "GRIP"})
    part = {"type": kind, **settings, "gripper": gripper}
    return {"type": raw["type"], "body_parts": {"right": part}}


__all__ = [
    "CONFIG_DIR", "CONTROLLERS", "SINGLE_ARM_ROBOTS", "ConfigError", "ControllerEntry", "HFMCConfig", "LawConfig",
    "TankConfig", "VICConfig", "VICForceConfig", "check_robot", "config_path", "controller", "controller_names",
    "law_settings", "load_config",
]

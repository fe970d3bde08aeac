"""The controllers, declared once: name -> config class, shipped JSON defaults, law, robosuite part.

Every table the backends and tasks need is read off :data:`CONTROLLERS`:

- ``controller("vic").json_path`` / ``.json_defaults()``: the shipped composite config
  (``configs/vic.json``), which robosuite's loader also reads by path;
- ``.config_class`` (:class:`~vilc_tasks.controllers.config.VICConfig`, ...) with its ``GAINS``,
  ``spec_fields(spec)`` and bounds: what the law's action sets and how a task bounds it;
- ``.law_class`` / :func:`make_law`: the backend-neutral law both backends run;
- ``.robosuite_part``: the arm part class robosuite builds, by name in
  :mod:`vilc_tasks.robosuite.controllers` (resolved on use, so that this module imports no
  simulator).

A controller is known by its name ("vic", "vic_force", "hfmc": the JSON file, the task option
``controller=...`` and the ManiSkill control mode) and by its law type ("VIC", "VIC_FORCE",
"HFMC": the ``type`` of robosuite's arm part and ManiSkill's ``VILCControllerConfig.law``).
"""
from __future__ import annotations

import copy
import importlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Mapping, Tuple, Type

from vilc_tasks.checks import ConfigError, jsonable
from vilc_tasks.controllers.config import CONFIG_DIR, HFMCConfig, LawConfig, VICConfig, VICForceConfig
from vilc_tasks.controllers.laws import HFMCLaw, VICLaw

ROBOSUITE_PARTS_MODULE = "vilc_tasks.robosuite.controllers"


@dataclass(frozen=True)
class ControllerEntry:
    """One controller of :data:`CONTROLLERS`.

    Attributes:
        name: the controller's name ("vic"), also the stem of its JSON file.
        law_type: the law's type name ("VIC"): robosuite's arm part ``type``, ManiSkill's ``law``.
        config_class: the law's config dataclass (unknown fields raise :class:`ConfigError`).
        law_class: the backend-neutral law, built from a ``config_class`` instance.
        robosuite_part: class name of robosuite's arm part in :data:`ROBOSUITE_PARTS_MODULE`.
    """

    name: str
    law_type: str
    config_class: Type[LawConfig]
    law_class: type
    robosuite_part: str

    @property
    def json_path(self) -> Path:
        """The shipped composite controller config (JSON) with this controller's defaults."""
        return CONFIG_DIR / f"{self.name}.json"

    def json_defaults(self) -> Dict[str, Any]:
        """The shipped JSON file as a dict (a fresh copy): ``{"type": "VILC", "body_parts":
        {"arms": {"right": {"type": law_type, ...fields, "gripper": {...}}}}}``."""
        with open(self.json_path) as f:
            return json.load(f)

    def settings(self, **overrides: Any) -> Tuple[str, Dict[str, Any]]:
        """The arm law of the shipped config with ``overrides``, validated: ``(law type, fields)``,
        the fields those of the config dataclass (JSON-serialisable). An unknown field raises
        :class:`ConfigError`."""
        part = copy.deepcopy(self.json_defaults()["body_parts"]["arms"]["right"])
        part.update(overrides)
        kind = part["type"]
        fields = {k: v for k, v in part.items() if k not in ("type", "gripper")}
        return kind, jsonable(controller_for_law(kind).config_class.from_dict(fields).to_dict())

    def config(self, **overrides: Any) -> LawConfig:
        """The config dataclass of the shipped defaults with ``overrides``."""
        _, fields = self.settings(**overrides)
        return self.config_class.from_dict(fields)

    def spec_fields(self, spec: Any) -> Dict[str, Any]:
        """The config fields a task spec implies (:meth:`LawConfig.spec_fields`)."""
        return self.config_class.spec_fields(spec)

    def make_law(self, settings: Mapping[str, Any]) -> Any:
        """The law built from config fields ``settings`` (unknown fields raise :class:`ConfigError`)."""
        return self.law_class(self.config_class.from_dict(settings))

    def robosuite_part_class(self) -> type:
        """robosuite's arm part class of this controller (imports robosuite)."""
        return getattr(importlib.import_module(ROBOSUITE_PARTS_MODULE), self.robosuite_part)


#: controller name -> its entry; the one table of the controllers
CONTROLLERS: Dict[str, ControllerEntry] = {
    entry.name: entry
    for entry in (
        ControllerEntry("vic", "VIC", VICConfig, VICLaw, "VICArm"),
        ControllerEntry("vic_force", "VIC_FORCE", VICForceConfig, VICLaw, "VICArm"),
        ControllerEntry("hfmc", "HFMC", HFMCConfig, HFMCLaw, "HFMCArm"),
    )
}


def controller_names() -> Tuple[str, ...]:
    """Names of the controllers ("vic", "vic_force", "hfmc"), in table order."""
    return tuple(CONTROLLERS)


def law_types() -> Tuple[str, ...]:
    """Law type names ("VIC", "VIC_FORCE", "HFMC"), in table order."""
    return tuple(e.law_type for e in CONTROLLERS.values())


def controller(name: str) -> ControllerEntry:
    """The entry of controller ``name``; :class:`ConfigError` naming the valid names otherwise."""
    try:
        return CONTROLLERS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown controller config {name!r}; valid names are {sorted(CONTROLLERS)}") from None


def controller_for_law(kind: str) -> ControllerEntry:
    """The entry whose law type is ``kind`` ("VIC", ...); :class:`ConfigError` otherwise."""
    for entry in CONTROLLERS.values():
        if entry.law_type == kind:
            return entry
    raise ConfigError(f"unknown controller type {kind!r}; valid types are {sorted(law_types())}")


def make_law(kind: str, settings: Mapping[str, Any]) -> Any:
    """Build a law from its type name ("VIC", "VIC_FORCE", "HFMC") and config fields
    (unknown fields raise :class:`ConfigError`)."""
    return controller_for_law(kind).make_law(settings)


__all__ = [
    "CONTROLLERS", "ControllerEntry", "controller", "controller_for_law", "controller_names", "law_types",
    "make_law",
]

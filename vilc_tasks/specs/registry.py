"""Where a task is declared once: its parameters dataclass, and the backend classes that register against it.

A task is a :class:`TaskParams` dataclass in ``vilc_tasks/specs/<task>.py`` (its ``SPEC``,
fields with defaults, units and validation; defining it declares the task) and one class per
backend decorated with :func:`register_task`. The gymnasium ids (``vilc/<Task>-v0``),
robosuite's task table and ManiSkill's ``VILC-<Task>-v1`` ids are all read from here. No
simulator is imported.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, ClassVar, Dict, Mapping, Optional, Tuple, TypeVar

from vilc_tasks.specs.base import TaskSpec, check_kwargs

#: task name -> its parameters class, in the order of declaration
_PARAMS: Dict[str, type] = {}
#: backend -> task name -> the backend's task class
_CLASSES: Dict[str, Dict[str, type]] = {}

C = TypeVar("C", bound=type)


class TaskParams:
    """Base of a task's parameters: a frozen dataclass both backends take as is.

    A subclass sets ``SPEC`` (its :class:`TaskSpec`; defining the class declares the task) and,
    for a task with a controller choice, ``VARIANTS`` (controller name -> spec, the default
    first) with a ``controller`` field. ``__post_init__`` checks and normalises the fields
    (raising ``ValueError`` naming the bad one); an unknown keyword raises ``TypeError``.
    """

    SPEC: ClassVar[TaskSpec]
    #: controller name -> spec, default first; empty for a task with one controller ("vic")
    VARIANTS: ClassVar[Mapping[str, TaskSpec]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "SPEC" in cls.__dict__:
            _PARAMS[cls.SPEC.name] = cls

    @classmethod
    def field_names(cls) -> Tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_kwargs(cls, kwargs: Dict[str, Any], owner: Optional[str] = None) -> "TaskParams":
        """The parameters in ``kwargs``, which loses them. With ``owner`` (a class name) the
        other keys are left for the caller; without, an unknown key raises ``TypeError`` naming
        the valid ones."""
        names = cls.field_names()
        if owner is None:
            check_kwargs(cls.__name__, kwargs, names)
        return cls(**{k: kwargs.pop(k) for k in names if k in kwargs})

    def _normalise(self, **values: Any) -> None:
        """Store checked, converted values on the frozen instance (for ``__post_init__``)."""
        for name, value in values.items():
            object.__setattr__(self, name, value)

    def _numbers(self, positive: Tuple[str, ...] = (), non_negative: Tuple[str, ...] = ()) -> Dict[str, float]:
        """The named fields as floats, each checked to be finite and > 0 (``positive``) or >= 0
        (``non_negative``); ``ValueError`` naming the first that is not (for ``__post_init__``)."""
        out: Dict[str, float] = {}
        for names, sign, ok in ((positive, "> 0", lambda v: v > 0), (non_negative, ">= 0", lambda v: v >= 0)):
            for name in names:
                value = getattr(self, name)
                try:
                    v = float(value)
                except (TypeError, ValueError):
                    v = math.nan
                if not (math.isfinite(v) and ok(v)):
                    raise ValueError(f"{type(self).__name__}.{name} must be a finite number {sign}, got {value!r}")
                out[name] = v
        return out

    @property
    def spec(self) -> TaskSpec:
        """The spec these parameters select (a controller variant's, where the task has several)."""
        return self.VARIANTS[self.controller] if self.VARIANTS else self.SPEC  # type: ignore[attr-defined]

    @property
    def control_law(self) -> str:
        """The arm's control law (the robosuite controller / ManiSkill control mode)."""
        return self.controller if self.VARIANTS else "vic"  # type: ignore[attr-defined]

    def controller_defaults(self) -> Dict[str, Any]:
        """Config fields of the control law these parameters imply; a task's
        ``controller_overrides`` update them."""
        return {}

    def default_horizon(self, control_freq: float) -> int:
        """Episode length in agent steps when the caller gives none."""
        return self.spec.horizon

    def attributes(self) -> Dict[str, Any]:
        """The task attributes these parameters set on an env (by default the fields themselves)."""
        return {name: getattr(self, name) for name in self.field_names()}


class SpecOf:
    """``SPEC`` of a backend task class: on the class, the registered default spec; on an
    env, the spec its parameters select (``env.params.spec``)."""

    def __get__(self, obj: Any, cls: type) -> TaskSpec:
        params = None if obj is None else obj.__dict__.get("params")
        return cls.PARAMS.SPEC if params is None else params.spec


def register_task(params: type, backend: Optional[str] = None) -> Callable[[C], C]:
    """Class decorator: register a backend's task class against its parameters class.

    The class gets ``PARAMS``; ``backend`` defaults to the class's ``BACKEND``. A class method
    ``_register_backend`` (if the class has one) is then called, e.g. to register ManiSkill ids.
    """
    if not (isinstance(params, type) and issubclass(params, TaskParams) and "SPEC" in params.__dict__):
        raise TypeError(f"register_task takes a task's TaskParams subclass, got {params!r}")

    def decorate(cls: C) -> C:
        name = params.SPEC.name
        cls.PARAMS = params
        table = _CLASSES.setdefault(backend or cls.BACKEND, {})
        if table.get(name, cls) is not cls:
            raise ValueError(f"task {name!r} is already registered on {backend or cls.BACKEND} by {table[name]}")
        table[name] = cls
        hook = getattr(cls, "_register_backend", None)
        if hook is not None:
            hook()
        return cls

    return decorate


def task_params() -> Dict[str, type]:
    """Task name -> parameters class of every declared task, alphabetical."""
    return {name: _PARAMS[name] for name in sorted(_PARAMS)}


def task_classes(backend: str) -> Dict[str, type]:
    """Task name -> the class registered on ``backend``, alphabetical by task name."""
    table = _CLASSES.get(backend, {})
    return {name: table[name] for name in sorted(table)}


def variant_suffixes(params: type) -> Dict[str, Dict[str, Any]]:
    """Id suffix -> make kwargs of a task's controller variants: ``""`` for the default, then
    ``"-<CONTROLLER>"`` with ``controller=...`` for each other controller."""
    out: Dict[str, Dict[str, Any]] = {"": {}}
    for controller, spec in params.VARIANTS.items():
        if spec is not params.SPEC:
            out[f"-{controller.upper()}"] = {"controller": controller}
    return out


def gym_id_kwargs() -> Dict[str, Dict[str, Any]]:
    """Gymnasium id -> make kwargs (``task`` and, for a variant, ``controller``) of every task
    registered on some backend; ordered as :func:`registered_task_ids`."""
    out = {}
    for name in sorted({name for table in _CLASSES.values() for name in table}):
        for suffix, kwargs in variant_suffixes(_PARAMS[name]).items():
            out[f"vilc/{name}{suffix}-v0"] = {"task": name, **kwargs}
    return out


def registered_task_ids() -> Tuple[str, ...]:
    """Gymnasium ids of every task registered on some backend, in a stable order: by task name,
    each task's default id first and then its other controllers (``vilc/<Task>-<CONTROLLER>-v0``)."""
    return tuple(gym_id_kwargs())

"""The checks every layer shares (configs, agents, envs, the leaderboard), written once.

- :func:`check_known_keys`: options or config keys must be known; the error,
  :class:`UnknownOptionError`, names the unknown ones and the valid ones.
- :func:`build_config`: a config dataclass from an instance, a mapping or keyword options,
  unknown keys refused by :func:`check_known_keys`.
- :func:`finite_action`: an action has the expected shape and no NaN or inf.
- :func:`jsonable`: nested containers of numpy values as plain JSON types.

Only the standard library and numpy are imported here, so any module may use it.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Collection, Iterable, Mapping, Optional, Tuple, Union

import numpy as np


class ConfigError(ValueError):
    """Raised for an unknown key, an out-of-range value or inconsistent bounds."""


class UnknownOptionError(ConfigError):
    """An unknown option or config key; the message lists the valid ones (a :class:`ConfigError`,
    so a ``ValueError``)."""


def check_known_keys(owner: str, given: Iterable[str], valid: Collection[str], what: str = "option") -> None:
    """Raise :class:`UnknownOptionError` if ``given`` holds a name not in ``valid``.

    Args:
        owner: who takes the options, as the message starts (e.g. ``"agent 'pets'"``, ``"VICConfig"``).
        given: the names passed.
        valid: the accepted names, listed in the message in the order given (sort a set first).
        what: what a name is: "option" or "key".
    """
    unknown = sorted(set(given) - set(valid))
    if unknown:
        choices = f"valid {what}s are {list(valid)}" if valid else f"it takes no {what}s"
        raise UnknownOptionError(f"{owner}: unknown {what}(s) {unknown}; {choices}")


def build_config(owner: str, config_cls: type, config: Any = None,
                 options: Optional[Mapping[str, Any]] = None) -> Any:
    """An instance of the dataclass ``config_cls`` from ``config`` (an instance, a mapping or None)
    with ``options`` (keyword values) on top.

    Raises :class:`UnknownOptionError` (naming ``owner`` and the valid fields) for a key that is
    not a field, ``TypeError`` for a ``config`` of another type.
    """
    options = dict(options or {})
    if config is None:
        config = {}
    if isinstance(config, Mapping):
        options = {**config, **options}
        config = None
    elif not isinstance(config, config_cls):
        raise TypeError(f"{owner} config must be a {config_cls.__name__} or a mapping, got {type(config).__name__}")
    check_known_keys(owner, options, [f.name for f in dataclasses.fields(config_cls)])
    return config_cls(**options) if config is None else dataclasses.replace(config, **options)


def finite_action(action: Any, shape: Union[int, Tuple[int, ...]], what: str = "action",
                  hint: str = "") -> np.ndarray:
    """``action`` as a float64 array of ``shape``; ``ValueError`` for another shape or a NaN / inf entry.

    Args:
        action: the action (array-like).
        shape: its expected shape (an int n means ``(n,)``).
        what: how the message names it (e.g. ``"VIC action"``).
        hint: appended to the NaN message, e.g. what the action entries are.
    """
    a = np.asarray(action, dtype=np.float64)
    shape = (int(shape),) if isinstance(shape, (int, np.integer)) else tuple(shape)
    if a.shape != shape:
        raise ValueError(f"{what} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} contains NaN or inf: {a}" + (f"; {hint}" if hint else ""))
    return a


def jsonable(value: Any) -> Any:
    """``value`` with mappings, lists, tuples and numpy values turned into JSON types (dict with
    str keys, list, bool, int, float), recursively; anything else is returned as it is."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, np.generic):
        return value.item()
    return value


__all__ = ["ConfigError", "UnknownOptionError", "build_config", "check_known_keys", "finite_action", "jsonable"]

"""Read-only attributes read through to an attribute of the owner, declared in one line each.

``goal_pos = Forwarded("ctrl", "Goal position (m, world).")`` on a class makes ``obj.goal_pos``
read ``obj.ctrl.goal_pos`` (a method forwards as the inner object's bound method). Assigning it
raises ``AttributeError``, as for a property without a setter. Only the standard library is
imported here, so any module may use it.
"""
from __future__ import annotations

from typing import Any, Optional

_NO_DEFAULT = object()


class Forwarded:
    """A read-only attribute: ``obj.<name>`` is ``obj.<target>.<name>``.

    Args:
        target: the owner's attribute that holds the inner object.
        doc: the attribute's docstring (shown by ``help`` and the API pages).
        default: returned where the inner object lacks the attribute; without it, the
            ``AttributeError`` of the inner object propagates.
    """

    def __init__(self, target: str, doc: str = "", default: Any = _NO_DEFAULT) -> None:
        self.target = target
        self.name: Optional[str] = None
        self.default = default
        self.__doc__ = doc or f"``{target}``'s attribute of the same name."

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, objtype: Optional[type] = None) -> Any:
        if obj is None:
            return self
        inner = getattr(obj, self.target)
        if self.default is _NO_DEFAULT:
            return getattr(inner, self.name)
        return getattr(inner, self.name, self.default)

    def __set__(self, obj: Any, value: Any) -> None:
        raise AttributeError(f"{type(obj).__name__}.{self.name} is read from {self.target}; it cannot be set")


__all__ = ["Forwarded"]

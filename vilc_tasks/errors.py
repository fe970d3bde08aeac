"""Errors shared across the package, below every other module (it imports nothing of it)."""
from __future__ import annotations


class UnknownNameError(KeyError, ValueError):
    """An unknown registry name (agent, profile, task); the message lists the valid choices.

    Subclasses both ``KeyError`` (it is a failed lookup) and ``ValueError`` (it is
    a bad argument), and prints its message without ``KeyError``'s quoting.
    """

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


__all__ = ["UnknownNameError"]

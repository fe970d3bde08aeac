"""TensorBoard logs of a learning agent's training: scalars against the env steps trained so far.

Every learning agent takes the option ``tensorboard_log``: a folder, or ``None`` (the default),
which logs nothing. With a folder its ``train`` writes TensorBoard event files there through
:class:`torch.utils.tensorboard.SummaryWriter` (the ``tensorboard`` package must be installed):
the return (sum of rewards) of every training episode (:data:`EPISODE_RETURN`) and what its
learning fits and searches (each agent's docstring names its tags). Read them with
``tensorboard --logdir FOLDER``.

Logging only reads what training computes anyway: it draws no random numbers and changes no
result. The folder says where a run's logs go, not how it learns, so it is part of no record's
protocol: ``vilc-bench --tensorboard DIR`` gives each entry its own folder below ``DIR``
(:func:`~vilc_tasks.bench.plans.tensorboard_logs`).
"""
from __future__ import annotations

import functools
import importlib.util
import math
import os
from typing import Any, Callable, Dict, Mapping, Optional, TypeVar

#: tag of the return (sum of rewards) of each training episode, at the env steps trained so far
EPISODE_RETURN = "train/episode_return"

F = TypeVar("F", bound=Callable[..., Dict[str, Any]])


def check_log_folder(value: Any) -> Optional[str]:
    """The ``tensorboard_log`` option ``value`` as a folder path (str), or None.

    Raises:
        ValueError: for anything but None, a str or an ``os.PathLike``.
    """
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (str, os.PathLike)):
        raise ValueError(f"tensorboard_log must be a folder path or None, got {value!r}")
    return os.fspath(value)


class TrainingLog:
    """Scalars of one training run into TensorBoard event files under ``folder``; with ``folder``
    None a log that writes nothing (every method does nothing).

    The writer opens at the first scalar, so a run that logs nothing leaves no file; after
    :meth:`close` the log writes nothing more. Usable as a context manager (closes at the end).

    Raises:
        ImportError: for a ``folder`` without the ``tensorboard`` package installed (at
            construction, before any training).
    """

    def __init__(self, folder: Optional[str] = None) -> None:
        if folder is not None and importlib.util.find_spec("tensorboard") is None:
            raise ImportError("tensorboard_log needs the 'tensorboard' package, which is not installed "
                              "(pip install tensorboard), or set tensorboard_log=None")
        self.folder = folder
        self._writer: Any = None

    @property
    def enabled(self) -> bool:
        """Whether scalars go anywhere."""
        return self.folder is not None

    def scalar(self, tag: str, value: float, step: int) -> None:
        """Log ``value`` under ``tag`` at ``step`` (env steps so far); NaN and inf are kept as such."""
        if self.folder is None:
            return
        if self._writer is None:
            from torch.utils.tensorboard import SummaryWriter  # needs tensorboard: imported where it is used

            self._writer = SummaryWriter(log_dir=self.folder)
        self._writer.add_scalar(tag, float(value), int(step))

    def scalars(self, values: Mapping[str, float], step: int) -> None:
        """Log every (tag, value) of ``values`` at ``step``."""
        for tag, value in values.items():
            self.scalar(tag, value, step)

    def episode_return(self, value: float, steps: int) -> None:
        """Log the return of a training episode that ended at ``steps`` env steps (:data:`EPISODE_RETURN`)."""
        self.scalar(EPISODE_RETURN, value, steps)

    def finite_scalar(self, tag: str, value: Optional[float], step: int) -> None:
        """Log ``value`` only where it is a finite number (e.g. a held-out loss, NaN without held-out data)."""
        if value is not None and math.isfinite(value):
            self.scalar(tag, value, step)

    def close(self) -> None:
        """Write out and close the event file; the log writes nothing afterwards."""
        if self._writer is not None:
            self._writer.close()
        self._writer, self.folder = None, None

    def __enter__(self) -> "TrainingLog":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def logs_training(train: F) -> F:
    """Decorate an agent's ``train(env, budget, seed)``: it runs with ``self._log``, a
    :class:`TrainingLog` of the agent's ``tensorboard_log`` option, closed when ``train`` returns
    or raises (``self._log`` then logs nothing again)."""

    @functools.wraps(train)
    def wrapper(self: Any, env: Any, budget: int, seed: int) -> Dict[str, Any]:
        with TrainingLog(self.config.tensorboard_log) as log:
            self._log = log
            try:
                return train(self, env, budget, seed)
            finally:
                self._log = TrainingLog()

    return wrapper  # type: ignore[return-value]


__all__ = ["EPISODE_RETURN", "TrainingLog", "check_log_folder", "logs_training"]

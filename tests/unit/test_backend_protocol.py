"""The calls VilcEnv makes on a backend's task env are one Protocol; every task class offers them."""
from __future__ import annotations

import typing

import pytest

from vilc_tasks.contract import ForceGainBackend, TaskBackend


def _methods(protocol: type) -> set:
    return {name for name, v in vars(protocol).items() if callable(v) and not name.startswith("_")}


def test_the_protocol_names_every_call_of_vilc_env():
    assert _methods(TaskBackend) == {"vilc_reset", "vilc_step", "vilc_observation", "terminated",
                                     "episode_metrics", "render_frame", "close"}
    assert _methods(ForceGainBackend) == {"default_action"}
    assert set(typing.get_type_hints(TaskBackend)) >= {"core", "control_freq"}


@pytest.mark.parametrize("backend", ["robosuite"])
def test_every_task_class_implements_the_backend_protocol(backend):
    from vilc_tasks.robosuite.tasks import TASKS

    for name, cls in TASKS.items():
        missing = sorted(m for m in _methods(TaskBackend) if not callable(getattr(cls, m, None)))
        assert not missing, f"{backend} {name} lacks {missing}"
    assert callable(getattr(TASKS["SweepForceTracking"], "default_action", None))

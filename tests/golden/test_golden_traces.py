"""Behaviour unchanged: every task on every backend replays its recorded golden trace.

The traces (``traces.npz``, written by ``golden_traces.py``) hold 20 steps of a fixed
seeded reset and action sequence per task id and backend. The tolerance (1e-6 relative,
plus 1e-6 of each array's largest magnitude) absorbs another x86-64 CPU's rounding and
catches any changed default, law or reading.

Contact-rich tasks are chaotic in their contacts: under another BLAS kernel path
(``OPENBLAS_CORETYPE=Haswell`` on an AVX-512 machine, as an AVX2-only CPU would run) robosuite's
Push first differs at step 8, with a 17 N contact spike, and DrawerOpening at step 14, while the
steps before agree bit for bit. ManiSkill's Push does the same between machines: replayed on an
AMD EPYC (the trace was recorded on another CPU) its first 10 steps agree bit for bit and the cube's contact
force first differs at step 10 (by 3.5 N, up to 21 N by step 18). For those the first
:data:`CONTACT_STEPS` steps are compared; every other trace is compared whole.
"""
from __future__ import annotations

import importlib.util
import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from golden_traces import FILE, cases, key, trace

RTOL = 1e-6
#: (task id, backend) whose later steps depend chaotically on float rounding, and how many
#: steps of them are compared
CONTACT_CHAOTIC = {("vilc/Push-v0", "robosuite"), ("vilc/Push-v0", "maniskill"), ("vilc/DrawerOpening-v0", "robosuite")}
CONTACT_STEPS = 6

with np.load(FILE) as _data:
    GOLDEN = {name: _data[name] for name in _data.files}
RECORDED = sorted({name.split("/")[0] for name in GOLDEN})


def test_every_task_and_backend_has_a_trace():
    # without the maniskill extra only the robosuite traces can be replayed
    have_maniskill = importlib.util.find_spec("mani_skill") is not None
    expected = [k for k in RECORDED if have_maniskill or k.endswith("@robosuite")]
    assert sorted(key(t, b) for t, b in cases()) == expected


@pytest.mark.parametrize("task_id,backend", cases(), ids=lambda v: str(v).split("/")[-1])
def test_replays_the_golden_trace(task_id, backend):
    now = trace(task_id, backend)
    for name, value in now.items():
        golden = GOLDEN[f"{key(task_id, backend)}/{name}"]
        assert value.shape == golden.shape, name
        if (task_id, backend) in CONTACT_CHAOTIC:
            value, golden = value[:CONTACT_STEPS], golden[:CONTACT_STEPS]
        np.testing.assert_allclose(value, golden, rtol=RTOL, atol=RTOL * (1.0 + np.abs(golden).max()),
                                   err_msg=f"{key(task_id, backend)}: {name}")

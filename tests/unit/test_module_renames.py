"""The former module names still import, with a DeprecationWarning naming the new module, and
give the new modules' objects."""
import importlib
import sys

import pytest

RENAMES = [
    ("vilc_tasks.agents.models", "vilc_tasks.agents.penn", "PENN"),
    ("vilc_tasks.robosuite.models", "vilc_tasks.robosuite.mjcf", "SpringSurfaceObject"),
    ("vilc_tasks.maniskill.agents", "vilc_tasks.maniskill.robots", "PandaCup"),
    ("vilc_tasks.robosuite.scene", "vilc_tasks.robosuite.base", "VilcTask"),
    ("vilc_tasks.maniskill.scene", "vilc_tasks.maniskill.base", "VilcManiSkillEnv"),
]


def test_vic_math_keeps_the_small_matrix_kernels_importable():
    from vilc_tasks.controllers import linalg, vic

    for name in ("cholesky", "cholesky_solve", "cross3", "kernel", "mm", "mv"):
        assert getattr(vic, name) is getattr(linalg, name)


@pytest.mark.parametrize("old, new, name", RENAMES)
def test_old_module_name_warns_and_gives_the_new_module(old, new, name):
    backend = new.split(".")[1]
    if backend in ("robosuite", "maniskill"):
        pytest.importorskip("robosuite" if backend == "robosuite" else "mani_skill")
    new_module = importlib.import_module(new)
    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=new.replace(".", r"\.")):
        old_module = importlib.import_module(old)
    assert old_module is new_module
    assert getattr(old_module, name) is getattr(new_module, name)
    package, _, leaf = old.rpartition(".")
    assert getattr(importlib.import_module(package), leaf) is new_module


def test_the_toys_former_push_names_warn_and_still_work():
    import numpy as np

    from vilc_tasks.toys import impedance

    with pytest.warns(DeprecationWarning, match="force_profile"):
        old = impedance.ImpedanceToy(push="constant", force=(0.0, 0.0, 5.0), horizon=3)
    new = impedance.ImpedanceToy(force_profile="constant", force=(0.0, 0.0, 5.0), horizon=3)
    for env in (old, new):
        env.reset(seed=0)
    a = np.zeros(1, np.float32)
    np.testing.assert_array_equal(old.step(a)[0], new.step(a)[0])
    with pytest.warns(DeprecationWarning, match="ExternalForce"):
        assert impedance.Push is impedance.ExternalForce
    with pytest.warns(DeprecationWarning, match="FORCE_KINDS"):
        assert impedance.PUSH_KINDS == impedance.FORCE_KINDS


def test_the_external_force_profiles_former_name_warns():
    from vilc_tasks import core

    with pytest.warns(DeprecationWarning, match="ExternalForceProfile"):
        assert core.PushProfile is core.ExternalForceProfile


def test_the_action_bounds_former_names_warn_and_old_binding_files_load():
    import numpy as np

    from vilc_tasks.agents.binding import EnvBinding
    from vilc_tasks.toys.impedance import ImpedanceToy

    env = ImpedanceToy(dofs=("x", "z"))
    binding = EnvBinding.from_env(env)
    assert binding.action_low == (20.0, 20.0) and binding.action_high == (2000.0, 2000.0)
    with pytest.warns(DeprecationWarning, match="action_low"):
        np.testing.assert_array_equal(env.stiffness_min, env.action_low)
    with pytest.warns(DeprecationWarning, match="action_high"):
        assert binding.stiffness_max == binding.action_high
    old = binding.to_dict()
    old["stiffness_min"], old["stiffness_max"] = old.pop("action_low"), old.pop("action_high")
    assert EnvBinding.from_dict(old) == binding  # an agent file written before the rename

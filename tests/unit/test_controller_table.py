"""The controllers' one table: every entry consistent, the task-implied fields, the shared checks."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from vilc_tasks.checks import ConfigError, UnknownOptionError, check_known_keys, finite_action, jsonable
from vilc_tasks.controllers import CONTROLLERS, config_path, controller, law_settings
from vilc_tasks.controllers.registry import controller_for_law, make_law
from vilc_tasks.core import law_overrides
from vilc_tasks.specs.tasks import SPEC_VARIANTS, SPECS


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_every_entry_is_consistent(name):
    entry = controller(name)
    assert config_path(name) == entry.json_path and entry.json_path.is_file()
    assert entry.json_defaults()["body_parts"]["arms"]["right"]["type"] == entry.law_type
    assert controller_for_law(entry.law_type) is entry
    law = make_law(entry.law_type, law_settings(name)[1])
    assert isinstance(law, entry.law_class) and isinstance(law.config, entry.config_class)
    cfg = law.config
    n_params = len(cfg.GAINS) if cfg.GAINS else len(cfg.adapted_dofs)
    assert law.control_dim == cfg.pose_dim + n_params
    # before any action the law runs on its configured gains (or initial stiffness)
    expected = cfg.default_gains() if cfg.GAINS else np.asarray(cfg.stiffness)[list(cfg.adapted_index)]
    np.testing.assert_array_equal(law.parameter_values(), expected)
    for lo, hi in cfg.gain_bounds():
        assert 0 < lo <= hi


def _spec_fields_as_written_before(spec, name):
    """The config fields of each controller as law_overrides spelled them out per name."""
    if name == "vic":
        return dict(adapted_dofs=list(spec.adapted_dofs), stiffness_min=spec.k_min, stiffness_max=spec.k_max,
                    stiffness=list(spec.fixed_stiffness))
    if name == "vic_force":
        return dict(stiffness=list(spec.fixed_stiffness), gamma_p_bounds=list(spec.action_bounds[0]),
                    gamma_d_bounds=list(spec.action_bounds[1]))
    return dict(k_lambda_bounds=list(spec.action_bounds[0]), d_lambda_bounds=list(spec.action_bounds[1]))


@pytest.mark.parametrize("task, name", [(t, "vic") for t in sorted(SPECS) if t not in SPEC_VARIANTS]
                         + [(t, c) for t, variants in sorted(SPEC_VARIANTS.items()) for c in variants])
def test_law_overrides_are_the_fields_the_spec_implies(task, name):
    spec = SPEC_VARIANTS.get(task, {}).get(name, SPECS[task])
    got = law_overrides(spec, name, {"nullspace_kp": 5.0})
    assert got == {"reference": "task", **_spec_fields_as_written_before(spec, name), "nullspace_kp": 5.0}
    assert list(got)[0] == "reference"
    kind, settings = law_settings(name, **got)
    bounds = make_law(kind, settings).config.gain_bounds()
    if spec.action_kind == "force_gains":
        assert bounds == tuple(tuple(b) for b in spec.action_bounds)


def test_an_unknown_controller_names_the_valid_ones():
    with pytest.raises(ConfigError, match=r"unknown controller config 'vik'.*'hfmc', 'vic', 'vic_force'"):
        controller("vik")
    with pytest.raises(ValueError, match=r"unknown controller type 'OSC'"):
        make_law("OSC", {})
    with pytest.raises(UnknownOptionError, match=r"VICConfig: unknown key\(s\) \['stifness'\]; valid keys are"):
        law_settings("vic", stifness=100.0)


def test_check_known_keys_and_finite_action():
    check_known_keys("X", ["a"], ["a", "b"])
    with pytest.raises(UnknownOptionError, match=r"agent 'y': unknown option\(s\) \['c'\]; valid options are \['a'\]"):
        check_known_keys("agent 'y'", ["c"], ["a"])
    with pytest.raises(ValueError, match="it takes no options"):
        check_known_keys("Z", ["c"], [])
    assert issubclass(UnknownOptionError, ConfigError) and issubclass(UnknownOptionError, ValueError)
    np.testing.assert_array_equal(finite_action([1, 2], 2), [1.0, 2.0])
    with pytest.raises(ValueError, match=r"VIC action must have shape \(3,\), got \(2,\)"):
        finite_action([1, 2], 3, "VIC action")
    with pytest.raises(ValueError, match=r"action contains NaN or inf: .*; entries are gains"):
        finite_action([np.nan], (1,), hint="entries are gains")


def test_jsonable_gives_plain_json_types():
    value = {1: (np.float32(0.5), np.int64(3), np.bool_(True)), "a": np.arange(2), "n": None, "s": "x"}
    out = jsonable(value)
    assert out == {"1": [0.5, 3, True], "a": [0, 1], "n": None, "s": "x"}
    assert [type(v) for v in out["1"]] == [float, int, bool]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        jsonable({"k": [np.float64(1.0)]})


def test_the_force_mode_adaptive_law_has_a_name_of_its_own():
    """``.adaptive_law`` is the force-tracking mode's adaptive law ("law" names the whole control law)."""
    from vilc_tasks.controllers.config import VICForceConfig
    from vilc_tasks.controllers.laws import LawFacade, VICLaw

    law = VICLaw(VICForceConfig())
    assert law.adaptive_law.gamma_p == VICForceConfig().gamma_p
    assert not hasattr(law, "law")  # the law object itself has no second name
    arm = LawFacade()
    arm.ctrl = law
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert arm.adaptive_law is law.adaptive_law
    assert not hasattr(arm, "law")

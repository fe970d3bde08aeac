"""Pure task rewards: numpy and torch agree, batched equals one-by-one."""
import numpy as np
import pytest
import torch

from vilc_tasks.specs import SPECS, CostWeights, impedance_cost, reward


@pytest.mark.parametrize("name", sorted(SPECS))
def test_reward_numpy_torch_batched(name):
    spec = SPECS[name]
    w = spec.cost_weights(alpha_R=0.05)
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(16, spec.obs_dim))
    nxt = rng.normal(size=(16, spec.obs_dim)) * 0.05
    act = rng.uniform(-1, 1, size=(16, spec.n_adapted))
    r_np = reward(obs, act, nxt, spec, w)
    r_t = reward(torch.tensor(obs), torch.tensor(act), torch.tensor(nxt), spec, w)
    assert r_np.shape == (16,)
    assert np.allclose(r_np, r_t.numpy())
    assert np.allclose(r_np, [reward(o, a, n, spec, w) for o, a, n in zip(obs, act, nxt)])
    assert np.all(r_np <= 0)


def test_cost_trades_deviation_against_stiffness():
    w = CostWeights(alpha_R=0.1)
    # holding a 10 N push: the stiffness minimising deviation + compliance cost is interior
    Ks = np.linspace(20, 2000, 200)
    cost = impedance_cost((10.0 / Ks)[:, None] * np.array([1, 0, 0]), np.zeros((200, 3)), Ks[:, None], w)
    k_best = Ks[np.argmin(cost)]
    assert 20 < k_best < 2000
    w_stiff = CostWeights(alpha_R=0.01)
    cost2 = impedance_cost((10.0 / Ks)[:, None] * np.array([1, 0, 0]), np.zeros((200, 3)), Ks[:, None], w_stiff)
    assert Ks[np.argmin(cost2)] > k_best  # lower alpha_R -> stiffer optimum


def test_negative_weight_rejected():
    with pytest.raises(ValueError, match="alpha_R"):
        CostWeights(alpha_R=-1.0)


@pytest.mark.parametrize("name", sorted(SPECS))
def test_task_params_defaults_and_unknown_keys(name):
    from vilc_tasks.specs.registry import task_params

    params = task_params()[name]
    assert params().spec is SPECS[name]
    with pytest.raises(TypeError, match="valid ones"):
        params.from_kwargs({"not_a_parameter": 1})


@pytest.mark.parametrize("kwargs", [dict(offset=(0.0, 0.0)), dict(offset=(0.1, 0.1, 0.0)), dict(table_friction=-0.1),
                                    dict(mass_range=(2.0, 1.0))])
def test_push_params_checks_shared_by_both_backends(kwargs):
    from vilc_tasks.specs.push import PushParams

    with pytest.raises(ValueError):
        PushParams(**kwargs)


def test_filling_succeeds_when_the_cup_keeps_most_of_the_water_that_landed():
    from vilc_tasks.specs.water import SUCCESS_FRACTION, kept_water

    counts = dict(n_in_cup=90, n_in_target=0, n_spilled=10, n_airborne=5, n_unreleased=20)
    assert kept_water(counts) == {"fraction_kept": 0.9, "success": 1.0}  # airborne and unreleased: not landed
    spilt = dict(counts, n_in_cup=30, n_spilled=70)
    assert kept_water(spilt)["success"] == 0.0 and kept_water(spilt)["fraction_kept"] < SUCCESS_FRACTION
    assert kept_water(dict(counts, n_in_cup=0, n_spilled=0)) == {"fraction_kept": 0.0, "success": 0.0}


@pytest.mark.parametrize("cls, field, bad", [
    ("water.WaterFillingParams", "flow_rate", 0.0), ("water.WaterFillingParams", "pour_start", -0.1),
    ("water.WaterPouringParams", "tilt_duration", float("nan")), ("water.WaterPouringParams", "settle_time", -1.0),
    ("drawer.DrawerOpeningParams", "damping", float("inf")), ("push.PushParams", "table_friction", "0.4 N"),
    ("sweep.SweepForceTrackingParams", "desired_force", 0.0), ("sweep.SweepForceTrackingParams", "friction", -0.2),
])
def test_task_params_name_the_number_out_of_range(cls, field, bad):
    import importlib

    module, name = cls.split(".")
    params = getattr(importlib.import_module(f"vilc_tasks.specs.{module}"), name)
    with pytest.raises(ValueError, match=f"{name}.{field} must be a finite number"):
        params(**{field: bad})
    ok = params()
    assert isinstance(getattr(ok, field), float)  # the checked values are stored as floats

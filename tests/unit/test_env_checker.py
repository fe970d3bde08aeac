"""vilc_tasks.check_env on the impedance toy: it passes on the contract and names what a broken env breaks."""
import warnings

import gymnasium as gym
import numpy as np
import pytest

from vilc_tasks import check_env
from vilc_tasks.env_checker import ContractError, ContractWarning
from vilc_tasks.toys.impedance import ImpedanceToy


@pytest.mark.parametrize("kwargs", [{}, {"f_ext_timing": "ahead"}, {"dofs": ("x", "z")},
                                    {"force_profile": "constant", "force": (0.0, 0.0, 5.0)}])
def test_the_toy_passes(kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error", ContractWarning)
        warnings.filterwarnings("ignore", "no step of the rollout sensed", ContractWarning)
        check_env(ImpedanceToy(**kwargs))


def test_a_push_sensed_with_the_sign_checked_gives_no_warning():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(ImpedanceToy(force_profile="constant", force=(0.0, 0.0, 5.0)))
    assert not [w for w in caught if issubclass(w.category, ContractWarning)]


class NoisyReward(ImpedanceToy):
    def step(self, action):
        obs, r, terminated, truncated, info = super().step(action)
        return obs, r + 0.1, terminated, truncated, info


class WrongMap(ImpedanceToy):
    def stiffness_to_action(self, K):
        return super().stiffness_to_action(K) * 0.5


class GlobalRandom(ImpedanceToy):
    def step(self, action):
        obs, r, terminated, truncated, info = super().step(action)
        return obs + np.float32(np.random.uniform(0, 1e-3)), r, terminated, truncated, info


class FlippedForce(ImpedanceToy):
    def _observe(self):
        obs = super()._observe()
        obs[self.obs_layout["f_ext"]] *= -1
        return obs


class StaleStiffness(ImpedanceToy):
    def _observe(self):
        obs = super()._observe()
        obs[self.obs_layout["stiffness"]] = self.action_low
        return obs


class WideActions(ImpedanceToy):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.action_space = gym.spaces.Box(-2.0, 2.0, self.action_space.shape, np.float32)


class Overlapping(ImpedanceToy):
    @property
    def obs_layout(self):
        layout = dict(super().obs_layout)
        layout["goal_pos"] = slice(layout["f_ext"].start + 1, layout["f_ext"].stop + 1)
        return layout


class NoLayout(ImpedanceToy):
    obs_layout = property(lambda self: (_ for _ in ()).throw(AttributeError("obs_layout")))


@pytest.mark.parametrize("cls, message", [
    (NoisyReward, "reward_fn .*step\\(\\) gave.*scores \\(obs, action, next_obs\\) exactly"),
    (WrongMap, "stiffness_to_action.*expected -1.0.*linear map"),
    (GlobalRandom, "same reset seed.*differ in their obs.*seeded in reset"),
    (StaleStiffness, "'stiffness' part is \\[20.0\\].*in effect"),
    (WideActions, "action space spans.*normalised to \\[-1, 1\\]"),
    (Overlapping, "parts overlap at indices"),
    (NoLayout, "lacks \\['obs_layout'\\].*SpecEnvContract"),
])
def test_a_broken_contract_raises_naming_the_fix(cls, message):
    with pytest.raises(ContractError, match=message):
        check_env(cls(force_profile="constant", force=(0.0, 0.0, 5.0)))


def test_a_flipped_force_sign_warns_naming_the_convention():
    env = FlippedForce(force_profile="constant", force=(0.0, 0.0, 5.0))
    with pytest.warns(ContractWarning, match="against the sensed f_ext.*negate"):
        check_env(env)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ContractWarning)
        check_env(env, warn=False)


def test_steps_is_checked():
    with pytest.raises(ValueError, match="steps must be an int of at least 2"):
        check_env(ImpedanceToy(), steps=1)

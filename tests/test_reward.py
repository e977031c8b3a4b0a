"""The reward module (sagin.env.reward): the named reward functions against hand-computed
values, the registry, and SwarmEnv.step using a registered reward."""

from __future__ import annotations

import numpy as np
import pytest

# pytest puts tests/ on sys.path (rootdir conftest, no package).
from envcheck import individual_rewards, make_env, random_policy

from sagin.config import REWARDS, ConfigError, load_config
from sagin.env import reward as rw
from sagin.env.options import EnvOptions


def _outcome(**kw: object) -> rw.SlotOutcome:
    """Three UAVs: UAV 0 and 1 share BS 0, UAV 2 is unserved; B = 2 Hz, SEE_ref = 0.5 bit/J."""
    base = dict(
        rate_bps_hz=np.array([1.0, 3.0, 0.0]),
        power_w=np.array([2.0, 4.0, 2.0]),
        links=np.array([0, 0, -1]),
        config_gains=np.array([[1.0, 2.0], [3.0, 1.0], [1.0, 1.0]]),
        snr_scale=np.array([1.0, 10.0]),
        bandwidth_hz=2.0,
        see_ref_bpj=0.5,
    )
    return rw.SlotOutcome(**{**base, **kw})  # type: ignore[arg-type]


def test_individual_term_is_see_over_the_reference():
    # SEE = B r / P = [1, 1.5, 0] bit/J; over SEE_ref = 0.5: [2, 3, 0].
    np.testing.assert_array_equal(rw.individual_see(_outcome()), [2.0, 3.0, 0.0])


@pytest.mark.parametrize(
    ("beta", "expected"),
    [
        (1.0, [2.0, 3.0, 0.0]),  # individual only (RB)
        (0.0, [5 / 3, 5 / 3, 5 / 3]),  # team: the mean of the individual terms
        (0.5, [11 / 6, 14 / 6, 5 / 6]),  # 0.5 * ind + 0.5 * 5/3
        (0.2, [0.4 + 0.8 * 5 / 3, 0.6 + 0.8 * 5 / 3, 0.8 * 5 / 3]),
    ],
)
def test_hybrid_is_beta_individual_plus_one_minus_beta_team(beta, expected):
    got = rw.hybrid_reward(_outcome(), EnvOptions(reward_beta=beta))
    np.testing.assert_allclose(got, expected, rtol=1e-14)
    np.testing.assert_allclose(rw.hybrid(np.array([2.0, 3.0, 0.0]), beta), expected, rtol=1e-14)


def test_difference_reward_subtracts_the_power_share_externality():
    """UAVs 0 and 1 share BS 0 (n = 2): SNRs s = gain * P/sigma^2 = [1, 3]. Without UAV 0,
    UAV 1 gains log2(1 + 3) - log2(1 + 3/2), weighted by B / P_1 = 0.5; symmetrically."""
    o = _outcome()
    d0 = (np.log2(1 + 1.0) - np.log2(1 + 0.5)) * (2.0 / 2.0)  # UAV 0's own gain d_0
    d1 = (np.log2(1 + 3.0) - np.log2(1 + 1.5)) * (2.0 / 4.0)
    ind = np.array([2.0 - d1 / 0.5, 3.0 - d0 / 0.5, 0.0])
    got = rw.difference_reward(o, EnvOptions(reward_beta=1.0))
    np.testing.assert_allclose(got, ind, rtol=1e-12)
    got = rw.difference_reward(o, EnvOptions(reward_beta=0.5))
    np.testing.assert_allclose(got, 0.5 * ind + 0.5 * ind.mean(), rtol=1e-12)


def test_the_builtin_rewards_are_registered_by_name():
    assert rw.get_reward("hybrid") is rw.hybrid_reward
    assert rw.get_reward("difference") is rw.difference_reward


def test_an_unknown_reward_names_the_option_and_the_choices():
    with pytest.raises(ConfigError, match=r"credit \(train\.credit\): unknown reward 'nope'.*"):
        rw.get_reward("nope")
    with pytest.raises(ConfigError, match=r"train\.credit: unknown reward 'nope'; registered: "):
        load_config("quick", overrides=["train.credit=nope"])
    with pytest.raises(ConfigError, match="difference, hybrid"):
        make_env(credit="nope")


def test_a_name_is_registered_once():
    with pytest.raises(ValueError, match="already registered"):
        rw.register_reward("hybrid", rw.hybrid_reward)


@pytest.fixture
def secrecy_rate_reward():
    """A reward registered for one test: each UAV's secrecy rate, energy ignored."""

    def reward(o: rw.SlotOutcome, options: EnvOptions) -> np.ndarray:
        del options
        return o.rate_bps_hz.copy()

    rw.register_reward("secrecy-rate", reward)
    yield "secrecy-rate"
    REWARDS.unregister("secrecy-rate")


def test_a_registered_reward_is_a_valid_train_credit(secrecy_rate_reward):
    cfg = load_config("quick", overrides=[f"train.credit={secrecy_rate_reward}"])
    assert cfg.train.credit == secrecy_rate_reward


def test_step_uses_a_registered_reward(secrecy_rate_reward):
    env = make_env(credit=secrecy_rate_reward)
    ref = make_env()
    env.reset(seed=3)
    ref.reset(seed=3)
    policy = random_policy(3)
    for _ in range(4):
        a = policy(env)
        _, r, _, _, info = env.step(a)
        _, r_ref, _, _, info_ref = ref.step(a)
        np.testing.assert_array_equal(r, info["secrecy_rate_bps_hz"])  # perfect CSI: the truth
        np.testing.assert_array_equal(info["secrecy_bits"], info_ref["secrecy_bits"])
        ind = individual_rewards(ref, info_ref)
        np.testing.assert_allclose(r_ref, 0.5 * ind + 0.5 * ind.mean(), rtol=1e-10)


def test_a_reward_of_the_wrong_shape_or_not_finite_is_refused():
    with pytest.raises(ValueError, match=r"shape \(2,\), not \(3,\)"):
        rw.check_rewards(np.zeros(2), 3, 1)
    with pytest.raises(FloatingPointError, match="slot 4: UAV 1"):
        rw.check_rewards(np.array([0.0, np.nan, 1.0]), 3, 4)

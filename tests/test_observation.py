"""The observation (sagin.env.observation) on its own: the swarm-rank feature, the
neighbours, the layout of the local observation and its agreement with SwarmEnv."""

from __future__ import annotations

import numpy as np
import pytest

# pytest puts tests/ on sys.path (rootdir conftest, no package).
from envcheck import make_env

from sagin.env.observation import SlotFeatures, gain_ranks


def test_gain_ranks_by_hand():
    # Best gain per (UAV, BS): BS 0 -> [1, 3, 3], BS 1 -> [2, 1, 0].
    gains = np.array([[[1.0, 0.5], [2.0, 0.1]], [[3.0, 0.0], [1.0, 0.0]], [[0.0, 3.0], [0.0, 0.0]]])
    np.testing.assert_array_equal(gain_ranks(gains), [[0.0, 1.0], [0.75, 0.5], [0.75, 0.0]])
    np.testing.assert_array_equal(gain_ranks(gains[:1]), [[0.5, 0.5]])


@pytest.fixture(scope="module")
def env():
    return make_env(lookahead=True, eve_feature=True, rank_feature=True)


def test_neighbours_nearest_first_within_range(env):
    obs = env.observer
    rng_m = obs.range_m
    pos = np.zeros((env.num_agents, 2))
    pos[:, 0] = [0.0, 0.3, 0.1, 2.0, 5.0][: env.num_agents]
    pos *= rng_m
    nb = obs.neighbours(pos).reshape(env.num_agents, -1, 3)
    # UAV 0: UAV 2 (0.1 R) first, then UAV 1 (0.3 R); UAVs 3, 4 out of range.
    np.testing.assert_allclose(nb[0, 0], [0.1, 0.0, 1.0], rtol=1e-6)
    np.testing.assert_allclose(nb[0, 1], [0.3, 0.0, 1.0], rtol=1e-6)
    assert np.all(nb[0, 2:] == 0.0)


def test_local_observation_layout(env):
    """x_u, look-ahead, Eve, rank, neighbours, loads: the sizes add up, and each part is where
    link_feature_columns and the observer say it is."""
    o, _ = env.reset(seed=0)
    ob = env.observer
    k, b, s = env.layout.num_headings, env.scenario.num_bs, len(env.scenario.ma_shifts_m)
    assert ob.lookahead_dim == k * b * s and ob.rank_dim == b
    assert ob.eve_dim == (1 + k) * len(env.scenario.eavesdropped)
    d = ob.state_dim + ob.lookahead_dim + ob.eve_dim + ob.rank_dim
    assert o["local"].shape == (env.num_agents, d + 3 * env.options.num_neighbors + b)
    rank0 = ob.state_dim + ob.lookahead_dim + ob.eve_dim
    np.testing.assert_allclose(o["local"][:, rank0 : rank0 + b], env.gain_ranks(), rtol=1e-6)
    cols = env.link_feature_columns()
    np.testing.assert_array_equal(cols[:, -2], rank0 + np.arange(b))
    np.testing.assert_array_equal(cols[:, -1], o["local"].shape[1] - b + np.arange(b))


def test_observe_is_the_environments_observation(env):
    o, _ = env.reset(seed=4)
    feats = SlotFeatures(env.candidate_gains, env._lookahead, env._eve)
    again = env.observer.observe(env._state(), env.scenario.goals_m, feats)
    for key in ("local", "global"):
        np.testing.assert_array_equal(again[key], o[key])
    assert env.observation_space is env.observer.space


def test_a_non_finite_observation_names_the_slot_and_the_uav(env):
    env.reset(seed=5)
    gains = env.candidate_gains.copy()
    gains[1, 0, 0] = np.nan
    with pytest.raises(FloatingPointError, match="slot 0: UAV 1's observation entry"):
        env.observer.observe(
            env._state(), env.scenario.goals_m, SlotFeatures(gains, env._lookahead, env._eve)
        )

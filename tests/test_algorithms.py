"""Every learning algorithm as SB3 uses one: built from the env alone, learn, save, load."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from sb3_contrib.common.maskable.utils import get_action_masks
from stable_baselines3.common.base_class import BaseAlgorithm

from policies import IPPO, MADDPG, MAPPO
from policies.factory import load_model
from sagin.config import load_config
from sagin.env.swarm import EnvOptions
from sagin.env.vec import SwarmVecEnv

U = 3
SMALL = [f"scenario.uav.count={U}", "scenario.channel.num_realizations=2"]
N = 40  # slots of a quick mission

ALGORITHMS: dict[type[BaseAlgorithm], str] = {MAPPO: "mappo", IPPO: "ippo", MADDPG: "maddpg"}
TINY: dict[type[BaseAlgorithm], dict[str, int]] = {
    MAPPO: {"n_steps": N, "batch_size": 60, "n_epochs": 2},
    IPPO: {"n_steps": N, "batch_size": 60, "n_epochs": 2},
    # One mission of masked random warm-up, then one of updates.
    MADDPG: {"learning_starts": N * U, "batch_size": 16, "buffer_size": 10 * N * U},
}


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """One intra-op thread (these small networks are slower on contended cores); restored."""
    n = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(n)


@pytest.fixture(scope="module")
def cfg():
    return load_config("quick", overrides=SMALL)


def _vec(cfg) -> SwarmVecEnv:
    return SwarmVecEnv(cfg, EnvOptions(csi="perfect"))


def _observations(model: BaseAlgorithm, vec: SwarmVecEnv, slots: int = 3):
    """A few (obs, masks) of one seeded mission, stacked: ``slots * U`` rows."""
    vec.seed(123)
    obs = vec.reset()
    batch, masks = [], []
    for _ in range(slots):
        m = get_action_masks(vec)
        batch.append(obs)
        masks.append(m)
        actions, _ = model.predict(obs, deterministic=True, action_masks=m)
        obs, *_ = vec.step(actions)
    stacked = {k: np.concatenate([o[k] for o in batch]) for k in batch[0]}
    return stacked, np.concatenate(masks)


@pytest.mark.parametrize("cls", list(ALGORITHMS), ids=list(ALGORITHMS.values()))
def test_learn_save_load(cls, cfg, tmp_path):
    vec = _vec(cfg)
    model = cls("MultiInputPolicy", vec, seed=0, device="cpu", **TINY[cls])
    model.learn(2 * N * U)
    assert model.num_timesteps == 2 * N * U

    obs, masks = _observations(model, vec)
    before, _ = model.predict(obs, deterministic=True, action_masks=masks)
    assert before.shape == (3 * U, len(vec.action_space.nvec))
    # Every chosen value is allowed by its mask.
    offsets = np.concatenate([[0], np.cumsum(vec.action_space.nvec)[:-1]])
    assert masks[np.arange(len(before))[:, None], offsets + before].all()

    path = tmp_path / "model.zip"
    model.save(path)
    safe = load_model(ALGORITHMS[cls], path, _vec(cfg), cfg, device="cpu")
    plain = cls.load(path, device="cpu")
    for loaded in (safe, plain):
        assert type(loaded) is cls
        after, _ = loaded.predict(obs, deterministic=True, action_masks=masks)
        np.testing.assert_array_equal(after, before)


@pytest.mark.parametrize("cls", list(ALGORITHMS), ids=list(ALGORITHMS.values()))
def test_critic_layout_from_env_and_explicit_kwargs_win(cls, cfg):
    vec = _vec(cfg)
    b = int(vec.action_space.nvec[1])  # the link head: one value per BS
    assert b == vec.swarm.scenario.num_bs

    def layout(model: BaseAlgorithm) -> dict:
        kwargs = model.policy_kwargs
        return kwargs.get("critic_extractor_kwargs", {}) if cls is not MADDPG else kwargs

    inferred = cls("MultiInputPolicy", vec, _init_setup_model=False)
    explicit_kwargs = {"num_agents": 7}
    user = {"critic_extractor_kwargs": explicit_kwargs} if cls is not MADDPG else explicit_kwargs
    explicit = cls("MultiInputPolicy", vec, policy_kwargs=user, _init_setup_model=False)
    if cls is IPPO:  # decentralized critic: nothing to infer
        assert layout(inferred) == {} and layout(explicit) == {"num_agents": 7}
    else:
        assert {k: layout(inferred)[k] for k in ("num_agents", "num_bs")} == {
            "num_agents": U,
            "num_bs": b,
        }
        assert {k: layout(explicit)[k] for k in ("num_agents", "num_bs")} == {
            "num_agents": 7,
            "num_bs": b,
        }
    assert explicit_kwargs == {"num_agents": 7}  # the caller's dict is left alone


@pytest.mark.parametrize("cls", list(ALGORITHMS), ids=list(ALGORITHMS.values()))
def test_mlp_policy_is_refused_on_dict_observations(cls, cfg):
    with pytest.raises(ValueError):
        cls("MlpPolicy", _vec(cfg), _init_setup_model=False)

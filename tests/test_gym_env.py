"""The single-agent Gymnasium view (``gymnasium.make("sagin/Swarm-v0")``), checked by SB3's own
checker and driven by single-agent tools."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from sb3_contrib import MaskablePPO
from stable_baselines3.common.env_checker import check_env

from sagin.env import ENV_ID, SwarmGymEnv
from sagin.env.actions import InvalidActionError

SMALL = ["scenario.uav.count=3", "scenario.channel.num_realizations=2"]


@pytest.fixture
def env() -> SwarmGymEnv:
    return gymnasium.make(ENV_ID, overrides=SMALL).unwrapped  # type: ignore[return-value]


def test_import_sagin_registers_the_id_without_importing_the_simulator():
    """``import sagin`` registers the id (a string entry point) and imports nothing heavy;
    ``gymnasium.make`` imports the environment when it is called."""
    code = (
        "import sys, gymnasium, sagin\n"
        "spec = gymnasium.spec(sagin.ENV_ID)\n"
        "heavy = sorted(m for m in ('sagin.env', 'sagin.phy', 'torch', 'scipy', 'policies')"
        " if m in sys.modules)\n"
        "print(spec.entry_point, heavy)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["sagin.env.single:SwarmGymEnv", "[]"]


def test_registered_and_passes_sb3_check_env_without_warnings(env):
    assert gymnasium.spec(ENV_ID).entry_point == "sagin.env.single:SwarmGymEnv"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, warn=True)
    u, nvec = env.swarm.num_agents, env.swarm.layout.nvec
    assert env.action_space.shape == (u * len(nvec),)
    assert env.observation_space["local"].shape == (
        u * env.swarm.observation_space["local"].shape[0],
    )


def test_the_global_state_is_every_uavs_so_one_copy_keeps_it(env):
    obs, _ = env.swarm.reset(seed=4)
    assert np.all(obs["global"] == obs["global"][0])
    flat, _ = env.reset(seed=4)
    np.testing.assert_array_equal(flat["global"], obs["global"][0])
    np.testing.assert_array_equal(flat["local"], obs["local"].reshape(-1))


def test_unmasked_sampling_flies_a_whole_mission_within_every_constraint(env):
    env.reset(seed=1)
    env.action_space.seed(1)
    total, truncated, steps = 0.0, False, 0
    while not truncated:
        _, r, terminated, truncated, info = env.step(env.action_space.sample())
        assert not terminated and np.isfinite(r)
        assert sum(info["violations"].values()) == 0
        total, steps = total + r, steps + 1
    assert steps == env.swarm.num_slots
    assert info["episode"]["see_swarm_bpj"] > 0


def test_masks_are_the_swarms_flattened_and_maskable_ppo_trains(env):
    env.reset(seed=2)
    np.testing.assert_array_equal(env.action_masks(), env.swarm.action_masks().reshape(-1))
    model = MaskablePPO("MultiInputPolicy", env, n_steps=40, batch_size=40, n_epochs=1, seed=0)
    model.learn(80)
    assert model.num_timesteps == 80


def test_refusing_masked_actions_is_an_option():
    strict = SwarmGymEnv(overrides=SMALL, invalid_action="raise")
    strict.reset(seed=0)
    layout = strict.swarm.layout
    for _ in range(strict.swarm.num_slots):
        masks = strict.swarm.action_masks()  # (U, sum(nvec))
        heads = zip(layout.offsets, layout.nvec, strict=True)
        allowed = np.stack([np.argmax(masks[:, o : o + n], axis=1) for o, n in heads], axis=1)
        banned = np.argwhere(~masks)
        if len(banned):
            u, col = banned[0]
            d = int(np.searchsorted(layout.offsets, col, side="right") - 1)
            bad = allowed.copy()
            bad[u, d] = col - layout.offsets[d]
            with pytest.raises(InvalidActionError):
                strict.step(bad.reshape(-1))
            return
        strict.step(allowed.reshape(-1))
    pytest.fail("no sub-action was ever masked out")


@pytest.mark.parametrize(
    ("make_bad", "message"),
    [
        (lambda a: a + 0.5, "no NaN or fractions"),
        (lambda a: a.astype(bool), "must be integers, got dtype bool"),
        (lambda a: a.astype(str), "must be integers, got dtype <U"),
        (lambda a: a[:-1], "must have shape"),
    ],
    ids=["fraction", "bool", "string", "short"],
)
def test_malformed_actions_through_the_gymnasium_id_are_refused(make_bad, message):
    """Through ``sagin/Swarm-v0`` as through SwarmEnv: the action is checked before any cast
    (a fraction was truncated, a bool or a string taken as an index)."""
    env = gymnasium.make(ENV_ID, overrides=SMALL)
    env.reset(seed=0)
    env.action_space.seed(0)
    good = env.action_space.sample()
    with pytest.raises(InvalidActionError, match=message):
        env.step(make_bad(good))
    env.step(good.astype(np.float64))  # integral floats are integers, as SwarmEnv takes them

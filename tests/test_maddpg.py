"""MADDPG-CSI on SB3: masks, CTDE structure, critic math, replay rows, save/load, learning."""

from __future__ import annotations

import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch as th
from sb3_contrib.common.maskable.utils import get_action_masks

from policies import MADDPG, SwarmReplayBuffer
from policies.callbacks import LatestCheckpointCallback
from policies.factory import algorithm_class, make_model
from policies.maddpg_policy import (
    gumbel_softmax_heads,
    mask_logits,
    masked_argmax,
    one_hot_actions,
    sample_masked,
)
from sagin.config import load_config
from sagin.env.missions import model_policy, random_policy, run_missions
from sagin.env.swarm import SwarmEnv
from sagin.env.vec import SwarmVecEnv
from sagin.variants import get_variant

ROOT = Path(__file__).resolve().parents[1]
U = 3
SMALL = [
    f"scenario.uav.count={U}",
    "scenario.channel.num_realizations=2",
    "maddpg.learning_starts=40",  # one mission of random masked actions
    "maddpg.batch_size=32",
]
VARIANT = get_variant("maddpg-csi")


def _setup(overrides=()):
    cfg = load_config("quick", overrides=[*SMALL, *overrides])
    vec = SwarmVecEnv(cfg, VARIANT.env_options(cfg))
    vec.seed(0)
    return cfg, vec


def _model(cfg, vec):
    return make_model("maddpg", vec, cfg, vec.swarm.scenario.num_bs, 40, seed=0, device="cpu")


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """As train.py: one intra-op thread (these small networks are slower on two contended
    cores); restored for the other test modules."""
    n = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(n)


@pytest.fixture(scope="module")
def setup():
    return _setup()


@pytest.fixture(scope="module")
def trained(setup):
    """A model after two missions: one of warm-up, one of updates."""
    cfg, vec = setup
    model = _model(cfg, vec)
    model.learn(2 * 40 * U)
    return model


def _random_masks(rng, n, nvec):
    """(n, sum(nvec)) random masks with at least one allowed value per head."""
    parts = []
    for k in nvec:
        m = rng.random((n, k)) < 0.3
        m[np.arange(n), rng.integers(0, k, n)] = True
        parts.append(m)
    return np.concatenate(parts, axis=1)


def _allowed(masks, actions, nvec):
    offsets = np.concatenate([[0], np.cumsum(nvec)[:-1]])
    return masks[np.arange(len(actions))[:, None], offsets + actions]


def _obs_tensors(model, batch, rng):
    """A random batch of swarm rows, shaped as the replay buffer returns them."""
    space = model.observation_space
    d_l, d_g = space["local"].shape[0], space["global"].shape[0]
    return {
        "local": th.as_tensor(rng.normal(size=(batch, U, d_l)), dtype=th.float32),
        "global": th.as_tensor(rng.normal(size=(batch, d_g)), dtype=th.float32),
    }


def test_maddpg_keeps_its_observation_where_the_profile_adds_the_rank_feature():
    """quick turns on train.rank_feature for the PPO variants; maddpg.rank_feature: false
    keeps MADDPG's (its 10-mission learning check: 1.55x random without, 1.19x with it)."""
    from sagin.variants import VARIANTS

    cfg = load_config("quick")
    assert cfg.train.rank_feature and cfg.maddpg.rank_feature is False
    assert VARIANTS["mappo-rbhr-ckm"].env_options(cfg).rank_feature
    assert not VARIANT.env_options(cfg).rank_feature
    follows = load_config("quick", overrides=["maddpg.rank_feature=null"])
    assert VARIANT.env_options(follows).rank_feature  # None: as train.rank_feature
    paper = load_config("paper")
    assert paper.maddpg.rank_feature is None and not VARIANT.env_options(paper).rank_feature
    on = load_config("paper", overrides=["maddpg.rank_feature=true"])
    assert VARIANT.env_options(on).rank_feature
    assert not VARIANTS["mappo-rbhr-csi"].env_options(on).rank_feature


def test_variant_and_config_wiring(setup):
    cfg, vec = setup
    assert VARIANT.algorithm == "maddpg" and algorithm_class("maddpg") is MADDPG
    assert VARIANT.options.csi == "perfect" and VARIANT.options.ma_mode == "antenna"
    assert list(vec.action_space.nvec) == [8, 4, 49, 49, 49, 49]  # the "full" actor
    model = _model(cfg, vec)
    m = cfg.maddpg
    assert model.replay_buffer.buffer_size == m.buffer_size  # rows = swarm slots
    assert model.learning_starts == m.learning_starts * U  # agent-steps, as SB3 counts
    assert model.batch_size == m.batch_size and model.tau == m.tau and model.gamma == m.gamma
    assert model.actor.optimizer.param_groups[0]["lr"] == m.actor_learning_rate
    assert model.critic.optimizer.param_groups[0]["lr"] == m.critic_learning_rate
    linear = [x.out_features for x in model.actor.latent if isinstance(x, th.nn.Linear)]
    assert linear == list(m.actor_hidden)
    assert model.actor.logits_net.out_features == int(vec.action_space.nvec.sum())
    linear = [x.out_features for x in model.critic.q_net[0] if isinstance(x, th.nn.Linear)]
    assert linear == list(m.critic_hidden)


@pytest.mark.parametrize(("unit", "updates"), [("slot", 2 * 40), ("mission", 2)])
def test_update_schedule_counts_slots_or_missions(unit, updates):
    """``maddpg.train_freq_unit``: DDPG's update every slot or the paper's one per episode,
    after the one warm-up mission (``learning_starts`` = 40 slots)."""
    cfg, vec = _setup([f"maddpg.train_freq_unit={unit}"])
    model = _model(cfg, vec)
    n = cfg.scenario.mission.num_slots
    assert model.train_freq.frequency == (n if unit == "mission" else 1)
    model.learn(total_timesteps=3 * n * U)
    assert model._n_updates == updates


def test_update_schedule_unit_is_checked():
    with pytest.raises(ValueError, match=r"maddpg\.train_freq_unit"):
        load_config("quick", overrides=["maddpg.train_freq_unit=episode"])


def test_masked_heads_never_pick_a_masked_value():
    rng = np.random.default_rng(0)
    nvec = [8, 4, 49, 49]
    masks = th.as_tensor(_random_masks(rng, 500, nvec))
    logits = mask_logits(th.randn(500, sum(nvec)) * 5, masks)
    for actions in (masked_argmax(logits, nvec), sample_masked(logits, nvec)):
        assert np.all(_allowed(masks.numpy(), actions.numpy(), nvec))
    hard = gumbel_softmax_heads(logits, nvec, temperature=1.0)
    assert th.all(hard[~masks] == 0)
    assert th.equal(hard.sum(-1), th.full((500,), float(len(nvec))))


def test_gumbel_straight_through_samples_the_softmax_and_passes_gradients():
    th.manual_seed(0)
    logits = th.tensor([[1.0, 0.0, -1.0, 2.0, 0.5]], requires_grad=True)
    nvec = [3, 2]
    samples = gumbel_softmax_heads(logits.expand(40_000, -1), nvec, temperature=0.7)
    expected = th.cat([th.softmax(h, -1) for h in th.split(logits.detach(), nvec, -1)], -1)
    th.testing.assert_close(samples.mean(0), expected[0], atol=0.01, rtol=0)
    (samples * th.arange(5.0)).sum().backward()
    assert logits.grad is not None and th.count_nonzero(logits.grad) > 0
    # the sampling used by exploration has the same distribution
    acts = sample_masked(logits.detach().expand(40_000, -1), nvec)
    freq = one_hot_actions(acts, nvec).mean(0)
    th.testing.assert_close(freq, expected[0], atol=0.01, rtol=0)


def test_predict_respects_env_and_random_masks(trained, setup):
    _, vec = setup
    nvec = vec.action_space.nvec
    obs = vec.reset()
    rng = np.random.default_rng(1)
    for _ in range(10):
        masks = _random_masks(rng, U, nvec)
        for det in (True, False):
            a, _ = trained.predict(obs, action_masks=masks, deterministic=det)
            assert a.shape == (U, len(nvec)) and np.all(_allowed(masks, a, nvec))
    # one observation, unbatched
    a, _ = trained.predict({k: v[0] for k, v in obs.items()}, action_masks=masks[0])
    assert a.shape == (len(nvec),)


def test_collected_actions_respect_the_stored_masks(trained):
    """Every warm-up and exploration action in the buffer was allowed by its slot's masks."""
    buf = trained.replay_buffer
    rows = buf.size()
    assert rows == 2 * 40
    masks = np.unpackbits(buf.action_masks[:rows], axis=-1, count=buf.mask_dim).astype(bool)
    actions = buf.actions[:rows].astype(np.int64)
    nvec = trained.action_space.nvec
    ok = _allowed(masks.reshape(-1, buf.mask_dim), actions.reshape(-1, len(nvec)), nvec)
    assert np.all(ok)
    # the headings were masked somewhere (the check is not vacuous)
    assert not masks[..., :8].all()
    # next masks of a slot are the masks of the following slot within a mission
    nxt = np.unpackbits(buf.next_action_masks[:rows], axis=-1, count=buf.mask_dim)
    np.testing.assert_array_equal(nxt[:39], masks[1:40])
    # at the mission's end (row 39) the last slot's masks stand in for the terminal ones
    np.testing.assert_array_equal(nxt[39], masks[39])
    assert buf.timeouts[39].all() and not buf.timeouts[:39].any()


def test_actor_sees_only_local(trained):
    rng = np.random.default_rng(2)
    obs = _obs_tensors(trained, 8, rng)
    obs2 = {**obs, "global": obs["global"] + 100 * th.randn_like(obs["global"])}
    th.testing.assert_close(trained.actor(obs), trained.actor(obs2), rtol=0, atol=0)
    g = {k: v.clone().requires_grad_(True) for k, v in obs.items()}
    trained.actor(g).sum().backward()
    assert g["global"].grad is None and th.count_nonzero(g["local"].grad) > 0


def test_critic_is_permutation_equivariant_and_agent_specific(trained):
    rng = np.random.default_rng(3)
    critic = trained.critic
    obs = _obs_tensors(trained, 4, rng)
    nvec = list(trained.action_space.nvec)
    acts = one_hot_actions(th.as_tensor(rng.integers(0, 4, (4, U, len(nvec)))), nvec)
    q = critic(obs, acts)
    assert q.shape == (4, U)
    perm = th.tensor([2, 0, 1])
    d = critic.state_dim
    g = obs["global"]
    blocks = g[:, : U * d].reshape(4, U, d)[:, perm].reshape(4, -1)
    obs_p = {"local": obs["local"][:, perm], "global": th.cat([blocks, g[:, U * d :]], 1)}
    th.testing.assert_close(critic(obs_p, acts[:, perm]), q[:, perm], rtol=1e-5, atol=1e-5)
    assert th.unique(q[0]).numel() == U  # agent-specific
    # the other agents' actions matter (centralized): change agent 0's action only
    acts2 = acts.clone()
    acts2[:, 0] = one_hot_actions(th.full((4, len(nvec)), 3), nvec)
    assert not th.allclose(critic(obs, acts2)[:, 1], q[:, 1])


def test_q_own_action_replaces_one_agent_at_a_time(trained):
    rng = np.random.default_rng(4)
    critic = trained.critic
    obs = _obs_tensors(trained, 5, rng)
    nvec = list(trained.action_space.nvec)
    buf = one_hot_actions(th.as_tensor(rng.integers(0, 4, (5, U, len(nvec)))), nvec)
    own = one_hot_actions(th.as_tensor(rng.integers(0, 4, (5, U, len(nvec)))), nvec)
    q = critic.q_own_action(obs, buf, own)
    for i in range(U):
        joint = buf.clone()
        joint[:, i] = own[:, i]
        th.testing.assert_close(q[:, i], critic(obs, joint)[:, i], rtol=1e-5, atol=1e-5)


def test_train_step_soft_updates_the_targets(setup):
    cfg, vec = setup
    model = _model(cfg, vec)
    model.learn(40 * U)  # the warm-up mission, no update yet
    assert model._n_updates == 0
    nets = [(model.actor, model.actor_target), (model.critic, model.critic_target)]
    before = [[p.detach().clone() for p in t.parameters()] for _, t in nets]
    online_before = [[p.detach().clone() for p in n.parameters()] for n, _ in nets]
    model.train(gradient_steps=1, batch_size=16)
    tau = model.tau
    for (net, target), old, old_online in zip(nets, before, online_before, strict=True):
        moved = False
        for p, t, t_old, p_old in zip(
            net.parameters(), target.parameters(), old, old_online, strict=True
        ):
            th.testing.assert_close(t, (1 - tau) * t_old + tau * p, rtol=1e-6, atol=1e-7)
            moved |= not th.equal(p, p_old)
        assert moved  # the online network took a gradient step
    for key in ("train/critic_loss", "train/actor_loss", "train/q_mean", "train/entropy"):
        assert np.isfinite(model.logger.name_to_value[key]), key


def test_replay_buffer_rows_shared_keys_and_pickle(setup):
    _, vec = setup
    space, nvec = vec.observation_space, vec.action_space.nvec
    buf = SwarmReplayBuffer(100 * U, space, vec.action_space, device="cpu", n_envs=U)
    assert buf.buffer_size == 100
    rng = np.random.default_rng(5)
    a_dim = int(nvec.sum())

    def obs():
        g = rng.normal(size=space["global"].shape).astype(np.float32)
        return {
            "local": rng.normal(size=(U, *space["local"].shape)).astype(np.float32),
            "global": np.broadcast_to(g, (U, g.size)).copy(),
        }

    stored = []
    for t in range(4):
        o, o2 = obs(), obs()
        m, m2 = _random_masks(rng, U, nvec), _random_masks(rng, U, nvec)
        act = rng.integers(0, 4, (U, len(nvec)))
        buf.stage_action_masks(m, m2)
        infos = [{"TimeLimit.truncated": t == 3} for _ in range(U)]
        buf.add(o, o2, act, np.arange(U, dtype=np.float32), np.full(U, t == 3), infos)
        stored.append((o, o2, m, m2, act))
    with pytest.raises(RuntimeError, match="stage_action_masks"):
        buf.add(o, o2, act, np.zeros(U), np.zeros(U), infos)
    bad = obs()
    bad["global"][1] += 1
    buf.stage_action_masks(m, m2)
    with pytest.raises(ValueError, match="differs between agents"):
        buf.add(bad, o2, act, np.zeros(U), np.zeros(U), infos)
    assert buf.pos == 4

    s = buf._get_samples(np.array([3, 0]))
    assert s.observations["local"].shape == (2, U, space["local"].shape[0])
    assert s.observations["global"].shape == (2, space["global"].shape[0])
    assert s.actions.shape == (2, U, len(nvec)) and s.rewards.shape == (2, U)
    assert s.action_masks.shape == (2, U, a_dim) and s.action_masks.dtype == th.bool
    o, o2, m, m2, act = stored[3]
    np.testing.assert_array_equal(s.observations["global"][0].numpy(), o["global"][0])
    np.testing.assert_array_equal(s.next_observations["local"][0].numpy(), o2["local"])
    np.testing.assert_array_equal(s.action_masks[0].numpy(), m)
    np.testing.assert_array_equal(s.next_action_masks[0].numpy(), m2)
    np.testing.assert_array_equal(s.actions[0].numpy(), act)
    # a time limit is no termination: the critic bootstraps through it (SB3 GH #284)
    assert float(s.dones.abs().sum()) == 0

    # pickled without the empty rows, restored in full
    blob = pickle.dumps(buf)
    full_size = sum(v.nbytes for n in buf._ROW_DICTS for v in getattr(buf, n).values())
    full_size += sum(getattr(buf, n).nbytes for n in buf._ROW_ARRAYS)
    assert len(blob) < 0.1 * full_size  # 4 of 100 rows
    back = pickle.loads(blob)
    assert back.observations["local"].shape[0] == 100 and back.pos == 4
    s2 = back._get_samples(np.array([3, 0]))
    for a, b in zip(s, s2, strict=True):
        if isinstance(a, dict):
            for k in a:
                assert th.equal(a[k], b[k])
        else:
            assert th.equal(a, b)


def test_save_load_identical_deterministic_actions(tmp_path, trained, setup):
    cfg, vec = setup
    obs = vec.reset()
    masks = get_action_masks(vec)
    a1, _ = trained.predict(obs, action_masks=masks, deterministic=True)
    trained.save(tmp_path / "m.zip")
    trained.save_replay_buffer(tmp_path / "rb.npz")
    loaded = MADDPG.load(tmp_path / "m.zip", device="cpu")
    a2, _ = loaded.predict(obs, action_masks=masks, deterministic=True)
    np.testing.assert_array_equal(a1, a2)
    for name in ("actor", "actor_target", "critic", "critic_target"):
        for p, q in zip(
            getattr(trained, name).parameters(), getattr(loaded, name).parameters(), strict=True
        ):
            assert th.equal(p, q), name
    # optimizer states (Adam moments) and the critic's own learning rate travel too
    assert loaded.critic.optimizer.param_groups[0]["lr"] == trained.critic_learning_rate
    assert len(loaded.actor.optimizer.state) == len(trained.actor.optimizer.state) > 0
    loaded.load_replay_buffer(tmp_path / "rb.npz")
    assert loaded.replay_buffer.size() == trained.replay_buffer.size()
    np.testing.assert_array_equal(
        loaded.replay_buffer.actions[:80], trained.replay_buffer.actions[:80]
    )
    # The file is an npz without pickle, and a buffer of another shape is refused.
    with np.load(tmp_path / "rb.npz", allow_pickle=False) as z:
        assert int(z["n_envs"]) == vec.num_envs
    for a, b in zip(
        (loaded.replay_buffer.observations, loaded.replay_buffer.shared_observations),
        (trained.replay_buffer.observations, trained.replay_buffer.shared_observations),
        strict=True,
    ):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
    np.testing.assert_array_equal(
        loaded.replay_buffer.action_masks, trained.replay_buffer.action_masks
    )
    other = MADDPG.load(tmp_path / "m.zip", device="cpu", buffer_size=999 * vec.num_envs)
    with pytest.raises(ValueError, match="buffer_size"):
        other.load_replay_buffer(tmp_path / "rb.npz")
    # evaluation (sagin.evaluate's model_policy) runs the loaded model on the SwarmEnv
    env = SwarmEnv(cfg, VARIANT.env_options(cfg, true_metrics=True), vec.swarm.scenario)
    res = run_missions(env, model_policy(loaded), [10_000])
    assert np.isfinite(res.see_bpj).all()


def test_latest_checkpoint_once_per_mission(setup, tmp_path):
    """Off-policy rollouts start every slot; the latest checkpoint is still once per mission."""
    cfg, vec = setup
    model = _model(cfg, vec)
    saved = []

    class Counting(LatestCheckpointCallback):
        def _write(self, path, save):
            saved.append((path.name, self.num_timesteps))

    per_mission = 40 * U
    cb = Counting(tmp_path / "latest.zip", per_mission, tmp_path / "rb.npz", 2 * per_mission)
    model.learn(3 * per_mission, callback=cb)
    models = [t for name, t in saved if name == "latest.zip"]
    buffers = [t for name, t in saved if name == "rb.npz"]
    assert models == [0, per_mission, 2 * per_mission, 3 * per_mission]
    assert buffers == [0, 2 * per_mission, 3 * per_mission]


@pytest.mark.slow
def test_maddpg_beats_a_random_masked_policy_on_a_tiny_instance():
    """10 missions of training (2 of warm-up) against random masked actions, same seeds.

    DDPG's schedule (an update every slot, 320 gradient steps): the learner's check. The
    paper's (the default, one per mission) takes 8 steps in 10 missions, too few for any
    learning check that fits the suite; its schedule is checked by counting updates above."""
    cfg, vec = _setup(
        [
            "scenario.channel.num_realizations=4",
            "maddpg.batch_size=64",
            "maddpg.learning_starts=80",
            "maddpg.train_freq_unit=slot",
        ]
    )
    model = _model(cfg, vec)
    model.learn(10 * 40 * U)
    env = SwarmEnv(cfg, VARIANT.env_options(cfg, true_metrics=True))
    seeds = list(range(10_000, 10_005))
    learned = run_missions(env, model_policy(model), seeds).mean_ci
    rand = run_missions(env, random_policy(env.layout.nvec), seeds).mean_ci
    assert learned[0] > 1.2 * rand[0], (learned, rand)


@pytest.mark.slow
def test_train_and_evaluate_maddpg_end_to_end(tmp_path):
    logdir = tmp_path / "logs"
    cmd = [
        sys.executable,
        str(ROOT / "train.py"),
        "--algo",
        "maddpg-csi",
        "--profile",
        "quick",
        *[a for kv in ("scenario.uav.count=2", *SMALL[1:]) for a in ("--set", kv)],
        "--episodes",
        "2",
        "--eval-every",
        "1",
        "--eval-episodes",
        "1",
        "--checkpoint-every",
        "1",
        "--logdir",
        str(logdir),
        "--no-progress",
    ]
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    (run,) = logdir.iterdir()
    for name in (
        "best_model.zip",
        "final_model.zip",
        "checkpoints/latest.zip",
        "checkpoints/latest_replay_buffer.npz",
        "checkpoints/model_80_steps.zip",
    ):
        assert (run / name).is_file(), name
    model = MADDPG.load(run / "final_model.zip", device="cpu")
    # the paper's schedule (the default): one update per mission after the warm-up mission
    assert model.num_timesteps == 2 * 40 * 2 and model._n_updates == 1
    (tb,) = (run / "tb").iterdir()
    assert tb.name == "train_1"

    # resume: the replay buffer comes back with the model
    proc = subprocess.run(
        [sys.executable, str(ROOT / "train.py"), "--resume", str(run), "--episodes", "3",
         "--eval-every", "1", "--eval-episodes", "1", "--no-progress"],
        cwd=tmp_path, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "at 160 of 240" in proc.stdout and "replay buffer restored: 80 slots" in proc.stdout
    assert MADDPG.load(run / "final_model.zip", device="cpu")._n_updates == 2

    proc = subprocess.run(
        [sys.executable, "-m", "sagin.evaluate", str(run), "--episodes", "1", "--no-plots"],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "maddpg-csi: SEE" in proc.stdout

"""ParallelEnvVec: any homogeneous PettingZoo ParallelEnv trained by the project's MAPPO/IPPO.

A masked toy env (:class:`ToyMaskedEnv`) with an agent that leaves mid-episode and one that
joins late, its masks in the observation or in the infos, flat or per dimension; the masks
are respected (the env raises on a masked action), an inactive sample changes no update,
both sources of the critic's global state work; and MPE's simple_spread (mpe2) trains.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.test import parallel_api_test
from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported

from policies import IPPO, MAPPO
from policies.mappo import active_samples, select_samples
from policies.wrappers import ParallelEnvVec


class ToyMaskedEnv(ParallelEnv):
    """Each agent picks a value per action dimension; reward 1 per dimension where it picks
    its target. Each slot masks a random half of the values (never all of a dimension).

    ``agent_{U-1}`` leaves (terminates) after ``leave_at`` slots, ``agent_{U}`` (when
    ``join_at`` is set) joins after ``join_at`` slots; the rest are truncated after
    ``horizon`` slots. ``step`` raises on a masked action or on an action of an agent not in
    ``agents`` (``strict``), so a run that completes sampled only allowed actions.

    :param mask_in: ``"obs"`` (Dict observation with ``action_mask``) or ``"info"``.
    :param multi: MultiDiscrete ``[K, 2]`` (masks as Gymnasium's per-dimension tuple) instead
        of ``Discrete(K)``.
    :param with_state: expose ``state_space`` and ``state()``.
    """

    metadata: dict[str, Any] = {"name": "toy_masked_v0", "render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        num_agents: int = 3,
        horizon: int = 6,
        leave_at: int | None = 2,
        join_at: int | None = None,
        mask_in: str = "obs",
        multi: bool = False,
        with_state: bool = True,
        strict: bool = True,
        values: int = 4,
    ) -> None:
        self.possible_agents = [f"agent_{i}" for i in range(num_agents + (join_at is not None))]
        self.horizon, self.leave_at, self.join_at = horizon, leave_at, join_at
        self.mask_in, self.multi, self.strict = mask_in, multi, strict
        self.nvec = [values, 2] if multi else [values]
        self.render_mode = None
        d = sum(self.nvec) + 1
        inner = spaces.Box(-1.0, 1.0, (d,), np.float32)
        if multi:
            self._act: spaces.Space[Any] = spaces.MultiDiscrete(self.nvec)
            mask_space: spaces.Space[Any] = spaces.Tuple([spaces.MultiBinary(n) for n in self.nvec])
        else:
            self._act = spaces.Discrete(values)
            mask_space = spaces.MultiBinary(values)
        self._obs = (
            spaces.Dict({"observation": inner, "action_mask": mask_space})
            if mask_in == "obs"
            else inner
        )
        if with_state:
            self.state_space = spaces.Box(-1.0, 1.0, (len(self.possible_agents) * d,), np.float32)
        self.violations = 0
        self.actions_taken = 0

    def observation_space(self, agent: str) -> spaces.Space[Any]:
        return self._obs

    def action_space(self, agent: str) -> spaces.Space[Any]:
        return self._act

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        if seed is not None or not hasattr(self, "rng"):
            self.rng = np.random.default_rng(seed)
        self.t = 0
        self.agents = list(
            self.possible_agents[: len(self.possible_agents) - (self.join_at is not None)]
        )
        self.targets = {
            a: [int(self.rng.integers(n)) for n in self.nvec] for a in self.possible_agents
        }
        self._new_masks()
        return self._observe(), self._infos()

    def step(self, actions: dict[str, Any]) -> Any:
        if set(actions) != set(self.agents):
            raise ValueError(f"actions for {sorted(actions)}, acting agents {self.agents}")
        rewards = {}
        for a, act in actions.items():
            act = np.atleast_1d(np.asarray(act))
            allowed = all(m[v] for m, v in zip(self.masks[a], act, strict=True))
            if not allowed:
                self.violations += 1
                if self.strict:
                    raise ValueError(f"{a} took the masked action {act.tolist()}")
            self.actions_taken += 1
            rewards[a] = float(sum(int(v == g) for v, g in zip(act, self.targets[a], strict=True)))
        self.t += 1
        terminations = {a: a == self.possible_agents[-1 - (self.join_at is not None)]
                        and self.leave_at is not None and self.t >= self.leave_at
                        for a in self.agents}  # fmt: skip
        truncations = {a: self.t >= self.horizon for a in self.agents}
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        if self.join_at is not None and self.t == self.join_at and self.t < self.horizon:
            joiner = self.possible_agents[-1]
            self.agents.append(joiner)
            rewards[joiner], terminations[joiner], truncations[joiner] = 0.0, False, False
        self._new_masks()
        obs = self._observe(list(actions) + [a for a in self.agents if a not in actions])
        infos = self._infos(list(obs))
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        return np.concatenate([self._features(a) for a in self.possible_agents])

    # internals
    def _new_masks(self) -> None:
        self.masks = {}
        for a in self.possible_agents:
            heads = []
            for n in self.nvec:
                m = (self.rng.random(n) < 0.5).astype(np.int8)
                m[self.rng.integers(n)] = 1
                heads.append(m)
            self.masks[a] = heads

    def _features(self, a: str) -> np.ndarray:
        onehot = np.concatenate(
            [
                np.eye(n, dtype=np.float32)[g]
                for n, g in zip(self.nvec, self.targets[a], strict=True)
            ]
        )
        return np.append(onehot, np.float32(self.t / self.horizon)).astype(np.float32)

    def _mask(self, a: str) -> Any:
        return tuple(self.masks[a]) if self.multi else self.masks[a][0]

    def _observe(self, agents: list[str] | None = None) -> dict[str, Any]:
        agents = self.agents if agents is None else agents
        if self.mask_in == "obs":
            return {
                a: {"observation": self._features(a), "action_mask": self._mask(a)} for a in agents
            }
        return {a: self._features(a) for a in agents}

    def _infos(self, agents: list[str] | None = None) -> dict[str, dict[str, Any]]:
        agents = self.agents if agents is None else agents
        if self.mask_in == "info":
            return {a: {"action_mask": self._mask(a)} for a in agents}
        return {a: {} for a in agents}


def _model(vec, cls=MAPPO, **kwargs):
    kwargs = {"n_steps": 12, "batch_size": 18, "n_epochs": 2, "seed": 0, "device": "cpu", **kwargs}
    return cls("MultiInputPolicy", vec, **kwargs)


# ---------------------------------------------------------------------- the toy env itself


@pytest.mark.parametrize("multi", [False, True])
def test_toy_env_passes_pettingzoo_parallel_api_test(multi):
    parallel_api_test(ToyMaskedEnv(multi=multi, join_at=3, horizon=8), num_cycles=30)


# ---------------------------------------------------------------------- spaces, state, pool


def test_global_state_from_state_or_pooled_observations():
    env = ToyMaskedEnv(num_agents=3)
    d = env.state_space.shape[0] // 3
    vec = ParallelEnvVec(env)
    assert vec.global_state == "state" and vec.num_envs == 3
    assert vec.observation_space["local"].shape == (d,)
    assert vec.observation_space["global"].shape == (3 * d,)
    assert tuple(vec.critic_dims) == (1, 0)
    obs = vec.reset()
    np.testing.assert_array_equal(obs["global"], np.tile(env.state(), (3, 1)))

    pooled = ParallelEnvVec(ToyMaskedEnv(num_agents=3, with_state=False))
    assert pooled.global_state == "pooled" and tuple(pooled.critic_dims) == (3, 0)
    assert pooled.observation_space["global"].shape == (3 * (d + 1),)
    obs = pooled.reset()
    rows = obs["global"][0].reshape(3, d + 1)
    np.testing.assert_array_equal(rows[:, :-1], obs["local"])  # every agent's own obs
    np.testing.assert_array_equal(rows[:, -1], 1.0)  # all present
    assert (obs["global"] == obs["global"][0]).all()  # the same for every agent
    assert ParallelEnvVec(ToyMaskedEnv(), global_state="pooled").global_state == "pooled"


@pytest.mark.parametrize("global_state", ["state", "pooled"])
def test_bare_constructor_reads_the_critic_layout_from_the_wrapper(global_state):
    vec = ParallelEnvVec(ToyMaskedEnv(num_agents=3), global_state=global_state)
    model = MAPPO("MultiInputPolicy", vec, device="cpu")
    critic = model.policy.vf_features_extractor
    assert (critic.num_agents, critic.num_bs) == tuple(vec.critic_dims)


def test_bad_input_is_refused_with_its_name():
    class Mixed(ToyMaskedEnv):
        def action_space(self, agent):
            return spaces.Discrete(7) if agent == "agent_1" else self._act

    with pytest.raises(ValueError, match="action_space\\('agent_1'\\)"):
        ParallelEnvVec(Mixed())
    with pytest.raises(ValueError, match="no state_space"):
        ParallelEnvVec(ToyMaskedEnv(with_state=False), global_state="state")
    with pytest.raises(ValueError, match="global_state='joint'"):
        ParallelEnvVec(ToyMaskedEnv(), global_state="joint")  # type: ignore[arg-type]

    class Continuous(ToyMaskedEnv):
        def action_space(self, agent):
            return spaces.Box(-1, 1, (2,))

    with pytest.raises(ValueError, match="Discrete or 1-D MultiDiscrete"):
        ParallelEnvVec(Continuous(mask_in="info"))

    vec = ParallelEnvVec(ToyMaskedEnv(mask_in="info"))
    vec.envs[0].reset(seed=0)
    with pytest.raises(ValueError, match=r"infos\['agent_0'\]\['action_mask'\] has 3 entries"):
        vec._mask_of("agent_0", None, {"action_mask": np.ones(3)})
    with pytest.raises(ValueError, match="allows no value of action dimension 0"):
        vec._mask_of("agent_0", None, {"action_mask": np.zeros(4)})


# ---------------------------------------------------------------------- masks


@pytest.mark.parametrize("mask_in", ["obs", "info"])
@pytest.mark.parametrize("multi", [False, True])
def test_masks_are_the_envs_in_sb3_contribs_flat_layout(mask_in, multi):
    env = ToyMaskedEnv(mask_in=mask_in, multi=multi)
    vec = ParallelEnvVec(env)
    vec.seed(3)
    vec.reset()
    assert is_masking_supported(vec)
    for _ in range(4):
        masks = get_action_masks(vec)
        assert masks.shape == (3, sum(env.nvec)) and masks.dtype == bool
        for u, a in enumerate(vec.agents):
            if a in env.agents:
                np.testing.assert_array_equal(masks[u], np.concatenate(env.masks[a]).astype(bool))
            else:
                assert not masks[u].any()  # inactive: nothing allowed
        rng = np.random.default_rng(0)
        heads = [np.split(m, np.cumsum(env.nvec)[:-1]) for m in masks]
        actions = np.array([[rng.choice(np.flatnonzero(h)) if h.any() else 0 for h in row]
                            for row in heads])  # fmt: skip
        vec.step(actions if multi else actions[:, 0])
    assert env.violations == 0


# ---------------------------------------------------------------------- leaving and joining


def test_an_agent_that_leaves_is_a_masked_noop_until_the_episode_ends():
    env = ToyMaskedEnv(num_agents=3, horizon=5, leave_at=2, with_state=False)
    vec = ParallelEnvVec(env)
    vec.seed(0)
    obs = vec.reset()
    done_at = {u: [] for u in range(3)}
    for t in range(1, 11):
        masks = vec.action_masks()
        actions = np.array([np.flatnonzero(m)[0] if m.any() else 3 for m in masks])
        obs, rewards, dones, infos = vec.step(actions)
        for u in np.flatnonzero(dones):
            done_at[u].append(t)
            info = infos[u]
            assert info["episode"]["l"] == (2 if u == 2 else 5)
            assert info["TimeLimit.truncated"] == (u != 2)  # left: terminated; others: time
            assert set(info["terminal_observation"]) == {"local", "global"}
        if t in (2, 3, 4):  # agent_2 has left, the others act
            assert not vec.action_masks()[2].any() and vec.action_masks()[:2].any(axis=1).all()
            np.testing.assert_array_equal(obs["local"][2], 0.0)
            assert obs["global"][0].reshape(3, -1)[2, -1] == 0.0  # absent from the pool
            if t > 2:
                assert rewards[2] == 0.0
    assert done_at == {0: [5, 10], 1: [5, 10], 2: [2, 7]}  # each agent's own episode ends
    assert env.violations == 0


def test_an_agent_that_joins_late_is_inactive_until_it_joins():
    env = ToyMaskedEnv(num_agents=2, horizon=6, leave_at=None, join_at=2)
    vec = ParallelEnvVec(env)
    assert vec.num_envs == 3
    vec.reset()
    active = []
    for _ in range(6):
        masks = vec.action_masks()
        active.append(masks.any(axis=1).tolist())
        vec.step(np.array([np.flatnonzero(m)[0] if m.any() else 0 for m in masks]))
    assert active == [[True, True, False]] * 2 + [[True, True, True]] * 4


# ---------------------------------------------------------------------- training


@pytest.mark.parametrize("cls", [MAPPO, IPPO])
@pytest.mark.parametrize(
    "env_kwargs",
    [
        {"mask_in": "obs"},
        {"mask_in": "info", "multi": True, "with_state": False, "join_at": 3},
    ],
    ids=["discrete-obs-mask-state", "multidiscrete-info-mask-pooled-join"],
)
def test_mappo_and_ippo_train_with_an_agent_leaving_mid_episode(cls, env_kwargs):
    env = ToyMaskedEnv(horizon=6, leave_at=2, **env_kwargs)
    model = _model(ParallelEnvVec(env), cls)
    model.learn(300)
    assert model.num_timesteps >= 300
    assert env.violations == 0 and env.actions_taken > 0  # strict: a masked action raises
    logged = model.logger.name_to_value
    for key in ("train/value_loss", "train/policy_gradient_loss", "train/entropy_loss"):
        assert np.isfinite(logged[key]), key


def test_two_copies_train_with_their_own_seeds():
    envs = [ToyMaskedEnv(mask_in="info"), ToyMaskedEnv(mask_in="info")]
    vec = ParallelEnvVec(envs)
    assert vec.num_envs == 6 and vec.seed(5)[::3] == [5, 6]
    vec.reset()
    assert envs[0].targets != envs[1].targets  # different seeds, different episodes
    _model(vec).learn(120)
    assert all(e.violations == 0 for e in envs)


def _collect(model):
    """One rollout into the model's buffer, as ``learn`` collects it."""
    _, callback = model._setup_learn(model.n_steps * model.n_envs)
    callback.on_training_start(locals(), globals())
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)


def _update(model, buffer, policy_state, optim_state):
    """The parameters after one ``train()`` on a copy of ``buffer`` from the given state."""
    model.policy.load_state_dict(policy_state)
    model.policy.optimizer.load_state_dict(optim_state)
    model.rollout_buffer = copy.deepcopy(buffer)
    np.random.seed(0)  # the buffer's minibatch permutation
    model.train()
    return [p.detach().clone() for p in model.policy.parameters()]


@pytest.mark.parametrize("myopic_heads", [False, True])
def test_a_departed_agent_contributes_no_loss_and_no_gradient(myopic_heads):
    env = ToyMaskedEnv(num_agents=3, horizon=6, leave_at=2, multi=myopic_heads)
    model = _model(ParallelEnvVec(env), batch_size=8, myopic_heads=myopic_heads)
    _collect(model)
    buffer = copy.deepcopy(model.rollout_buffer)
    active = active_samples(buffer.action_masks)
    assert active is not None and (~active).sum() >= 6  # agent_2 after it left
    assert active[:, :2].all()  # the agents that stay are active throughout
    policy_state = copy.deepcopy(model.policy.state_dict())
    optim_state = copy.deepcopy(model.policy.optimizer.state_dict())
    before = [p.detach().clone() for p in model.policy.parameters()]
    reference = _update(model, buffer, policy_state, optim_state)
    assert any(not th.equal(a, b) for a, b in zip(before, reference, strict=True))

    def perturbed(where):
        rng = np.random.default_rng(1)
        buf = copy.deepcopy(buffer)
        k = int(where.sum())
        for key in buf.observations:
            buf.observations[key][where] = rng.normal(size=(k, buf.observations[key].shape[-1]))
        buf.actions[where] = rng.integers(0, 2, size=(k, buf.actions.shape[-1]))
        for name in ("returns", "advantages", "values", "log_probs"):
            getattr(buf, name)[where] = rng.normal(scale=100.0, size=k)
        return buf

    # Anything an inactive sample holds (obs, action, return, advantage, old value and
    # log-probability) leaves the update bit for bit as it was: zero loss, zero gradient.
    same = _update(model, perturbed(~active), policy_state, optim_state)
    for a, b in zip(reference, same, strict=True):
        th.testing.assert_close(a, b, rtol=0, atol=0)
    # One active sample's advantage changed does change it: the test sees a contribution.
    step, agent = np.argwhere(active)[0]
    changed = copy.deepcopy(buffer)
    changed.advantages[step, agent] += 1.0
    other = _update(model, changed, policy_state, optim_state)
    assert any(not th.equal(a, b) for a, b in zip(reference, other, strict=True))


def test_active_samples_and_select_samples():
    masks = np.array([[[1, 0], [0, 0]], [[0, 1], [1, 1]]], dtype=np.float32)
    np.testing.assert_array_equal(active_samples(masks), [[True, False], [True, True]])
    assert active_samples(np.ones((3, 2, 4))) is None
    from sb3_contrib.common.maskable.buffers import MaskableDictRolloutBufferSamples

    t = th.arange(4.0)
    samples = MaskableDictRolloutBufferSamples(
        {"local": t[:, None]}, t, t, t, th.arange(8.0), t, th.ones(4, 2)
    )
    keep = th.tensor([True, False, False, True])
    out = select_samples(samples, keep)
    assert out.observations["local"].flatten().tolist() == [0.0, 3.0]
    assert out.actions.tolist() == [0.0, 3.0]
    assert out.advantages.tolist() == [0.0, 1.0, 6.0, 7.0]  # two packed entries per sample


# ---------------------------------------------------------------------- a real PettingZoo env


def test_mpe_simple_spread_trains_a_few_updates():
    simple_spread_v3 = pytest.importorskip("mpe2.simple_spread_v3")
    env = simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=False)
    vec = ParallelEnvVec(env)
    assert vec.global_state == "state" and vec.num_envs == 3
    assert vec.observation_space["local"].shape == (18,)
    assert vec.observation_space["global"].shape == (54,)
    model = MAPPO("MultiInputPolicy", vec, n_steps=50, batch_size=75, n_epochs=2, seed=0,
                  device="cpu")  # fmt: skip
    model.learn(3 * 50 * 3)
    assert len(model.ep_info_buffer) == 3 * 6 and model.ep_info_buffer[0]["l"] == 25
    assert all(np.isfinite(e["r"]) for e in model.ep_info_buffer)
    assert np.isfinite(model.logger.name_to_value["train/value_loss"])


def test_the_mpe_example_trains_at_its_tiny_budget(capsys):
    pytest.importorskip("mpe2.simple_spread_v3")
    from examples import train_mpe

    threads = str(th.get_num_threads())  # leave the session's setting as it is
    result = train_mpe.main(["--tiny", "--torch-threads", threads])
    assert result["frames"] >= 400 and np.isfinite(result["mean_return"])
    assert "simple_spread_v3 mappo: mean return" in capsys.readouterr().out

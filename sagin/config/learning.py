"""Training and the learned and optimized baselines: MAPPO-RBHR (Table III, :class:`TrainConfig`),
the channel knowledge map (:class:`CKMConfig`), alternating optimization (:class:`AOConfig`)
and MADDPG (:class:`MADDPGConfig`), with the table of reward names (:data:`REWARDS`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from sagin.config.validation import (
    _finite,
    _non_negative,
    _positive,
    _require,
)
from sagin.registry import Registry

REWARDS: Registry[object] = Registry("reward", builtin=("hybrid", "difference"))
"""The reward functions ``train.credit`` may name, and their objects: the one table of them. A
configuration naming an unknown reward is refused when it is loaded; the functions (each a
:data:`sagin.env.reward.RewardFn`, a type this lowest layer cannot name) are registered by
:mod:`sagin.env.reward` (the built-in ones) and by plugins
(:func:`sagin.env.reward.register_reward`)."""


@dataclass(frozen=True)
class TrainConfig:
    """MAPPO-RBHR hyperparameters (Table III).

    Six of its fields are the environment's reward and observation options (``reward_beta``,
    ``credit``, ``lookahead``, ``eve_feature``, ``rank_feature``, ``reward_position``): this is
    their one definition, which :class:`sagin.env.options.EnvOptions` takes by name.
    """

    actor_hidden: tuple[int, ...] = (128, 128)
    """Actor hidden layer widths."""
    critic_hidden: tuple[int, ...] = (256, 256, 256)
    """Centralized critic hidden layer widths."""
    activation: Literal["tanh", "relu"] = "tanh"
    """Hidden activation."""
    learning_rate: float = 1e-4
    """Adam learning rate (actor and critic)."""
    learning_rate_final: float | None = None
    """Learning rate at the end of training, annealed linearly from ``learning_rate`` over the
    run (SB3's ``LinearSchedule``); None keeps it constant (Table III)."""
    gamma: float = 0.99
    """Discount factor."""
    gae_lambda: float = 0.95
    """GAE parameter lambda."""
    clip_range: float = 0.2
    """PPO clipping epsilon."""
    clip_range_vf: float = 0.2
    """Value clipping xi (eq. vf)."""
    n_epochs: int = 10
    """E_ppo epochs per update."""
    batch_size: int = 256
    """Mini-batch size."""
    ent_coef: float = 0.01
    """Entropy weight c_2."""
    ent_coef_final: float | None = None
    """Entropy weight at the end of training, annealed linearly from ``ent_coef`` over the run
    (``MAPPO(ent_coef_final=...)``); None keeps it constant (Table III). Not in the paper;
    MODEL.md."""
    vf_coef: float = 0.5
    """Value-loss weight c_1."""
    target_kl: float = 0.015
    """KL early-stop threshold kappa."""
    reward_beta: float = 0.5
    """Hybrid-reward weight beta (individual vs team); 1.0 is the individual-only reward (RB
    ablation). An environment option (:class:`sagin.env.options.EnvOptions`)."""
    value_normalization: bool = True
    """Critic predicts normalized values (running mean/std of the returns, as the reference
    MAPPO implementation's ValueNorm); paper silent (MODEL.md)."""
    episodes: int = 10000
    """Training episodes E."""
    episodes_per_update: int = 1
    """Episodes collected per PPO update (Algorithm 1: one)."""
    credit: str = "hybrid"
    """The reward function, by its name in :data:`REWARDS` (a plugin registers others with
    :func:`sagin.env.reward.register_reward`):
    ``hybrid`` mixes each UAV's own SEE (the paper's ``r_ind``) with the swarm's mean;
    ``difference`` first subtracts the SEE its power share costs the UAVs served with it
    (:func:`sagin.env.reward.power_share_externality`), so that the individual term credits a
    UAV with its contribution to the swarm's SEE (not in the paper; MODEL.md: measured, not
    the default). An environment option."""
    lookahead: bool = False
    """Observation option: the CSI source's candidate gains of every (link, shift) at the
    position each heading leads to in the local observation
    (:meth:`sagin.env.swarm.SwarmEnv.lookahead_gains`, ``K_dir B N_sh`` values). The reward is
    scored at the next position, which the default observation (gains at the current position,
    the paper's) does not show (MODEL.md). An environment option."""
    myopic_heads: bool = False
    """Per-head credit (``MAPPO(myopic_heads=True)``): the link and MA heads learn from the
    one-step TD residual, the heading head from GAE(lambda); not in the paper, MODEL.md."""
    team_heads: bool = False
    """Per-head credit (``MAPPO(team_heads=True)``): the link and MA heads learn from the
    swarm's mean advantage (the team reward's GAE, exactly: the hybrid rewards average to the
    team reward), the heading head from the UAV's own hybrid advantage; not in the paper,
    MODEL.md."""
    eve_feature: bool = False
    """Observation option: each UAV's single-user secrecy margin on the GBS link,
    :meth:`sagin.env.swarm.SwarmEnv.eve_margins` (one value at the current position, plus one
    per heading's next position with ``lookahead``); from the CSI source's paths and the known
    Eve channel, no acquisition (not in the paper, MODEL.md). An environment option."""
    rank_feature: bool = False
    """Observation option: for every BS, where the UAV's best candidate gain on it ranks among
    the swarm's (:meth:`sagin.env.swarm.SwarmEnv.gain_ranks`, 0 the weakest, 1 the strongest;
    ``B`` values). From the map features every UAV already has, so no acquisition; what a UAV
    needs to know whether it is the one that should yield a shared BS (not in the paper,
    MODEL.md). An environment option."""
    actor_input: Literal["local", "global"] = "local"
    """What the actor reads: its local observation (decentralized execution, the paper) or
    the local observation and the critic's global state (``global``: a diagnostic of how much
    of a gap is missing information, not a deployable policy; MODEL.md)."""
    link_head: Literal["linear", "per_bs"] = "linear"
    """The actor's link head: a linear layer of the actor's latent, one logit per BS (the
    paper's, SB3's), or one small network shared by all BSs scoring each BS from its own
    observation columns (``per_bs``, :class:`policies.actor_critic.PerBSLinkHead`; not in the
    paper, MODEL.md)."""
    reward_position: Literal["next", "current"] = "next"
    """Where the training reward scores a slot's link and MA: the position the UAV flies to
    (``next``, the objective every method is measured on) or the position the observation
    describes (``current``, the paper's r_{u,n} at q_u[n]); MODEL.md. Only the reward changes:
    ``info`` metrics stay at the next position, so both train for the same measured objective.
    An environment option."""
    bc_missions: int = 50
    """Warm-started arms (``mappo-rbhr-ckm-bc``): teacher missions behaviour-cloned before PPO,
    the first of the seed's training missions (not in the paper; MODEL.md)."""
    bc_epochs: int = 50
    """Warm-started arms: passes of behaviour cloning over the teacher's missions."""
    bc_learning_rate: float = 1e-3
    """Warm-started arms: Adam learning rate of behaviour cloning."""
    average_from: float | None = None
    """Weight averaging (``policies.callbacks.WeightAveragingCallback``): the fraction of the
    training missions after which the policy's parameters are averaged with equal weights,
    every ``average_every`` missions; ``final_model.zip`` is then the average and
    ``last_iterate_model.zip`` the last update's policy. None: the final model is the last
    iterate (the paper). Not in the paper; MODEL.md."""
    average_every: int = 30
    """Weight averaging: missions between two samples of the average."""
    num_seeds: int = 10
    """Independent seeds for the experiments."""

    def __post_init__(self) -> None:
        _require(all(w >= 1 for w in self.actor_hidden), "train.actor_hidden", "widths >= 1")
        if self.average_from is not None:
            _require(
                0 <= self.average_from < 1,
                "train.average_from",
                f"must be in [0, 1) (a fraction of the training missions), got {self.average_from}",
            )
        _require(self.average_every >= 1, "train.average_every", "must be >= 1 (missions)")
        _require(all(w >= 1 for w in self.critic_hidden), "train.critic_hidden", "widths >= 1")
        _positive("train.learning_rate", self.learning_rate)
        if self.learning_rate_final is not None:
            _non_negative("train.learning_rate_final", self.learning_rate_final)
        for name in ("gamma", "gae_lambda", "reward_beta"):
            v = getattr(self, name)
            _require(0 <= v <= 1, f"train.{name}", f"must be in [0, 1], got {v}")
        _positive("train.clip_range", self.clip_range)
        _positive("train.clip_range_vf", self.clip_range_vf)
        _require(self.n_epochs >= 1, "train.n_epochs", "must be >= 1")
        _require(self.batch_size >= 2, "train.batch_size", "must be >= 2")
        _non_negative("train.ent_coef", self.ent_coef)
        if self.ent_coef_final is not None:
            _non_negative("train.ent_coef_final", self.ent_coef_final)
        _non_negative("train.vf_coef", self.vf_coef)
        _positive("train.target_kl", self.target_kl)
        _require(self.episodes >= 1, "train.episodes", "must be >= 1")
        _require(
            not (self.myopic_heads and self.team_heads),
            "train.team_heads",
            "cannot be combined with train.myopic_heads (one credit per head)",
        )
        _require(self.episodes_per_update >= 1, "train.episodes_per_update", "must be >= 1")
        _require(self.num_seeds >= 1, "train.num_seeds", "must be >= 1")
        _require(self.bc_missions >= 1, "train.bc_missions", "must be >= 1")
        _require(self.bc_epochs >= 1, "train.bc_epochs", "must be >= 1")
        _positive("train.bc_learning_rate", self.bc_learning_rate)
        _require(self.credit in REWARDS, "train.credit", REWARDS.unknown(self.credit))


SHADOW_THRESHOLD_DB = 6.0
"""Default of ``ckm.refresh.shadow_threshold_db`` [dB] (the shadow estimator's test)."""


@dataclass(frozen=True)
class RefreshConfig:
    """The map's online refresh (not in the paper; :class:`sagin.ckm.refresh.RefreshedCKMCSI`):
    UAVs measure A2G links' path features during the missions (``links``), and the map's
    predictions are corrected by the measured residuals (MODEL.md, "A map that ages").
    It does not change the map itself (not in the map's hash)."""

    samples_per_slot: int = 0
    """Links measured each slot (at most; one CSI acquisition each, counted; ``links`` says
    which are candidates); 0 turns the refresh off."""
    bandwidth_m: float = 25.0
    """Width of the Gaussian kernel that spreads a measured residual over space [m]."""
    prior_weight: float = 1.0
    """Kernel weight of the map itself against the measurements: far from every measurement
    the correction falls to 0 (the map)."""
    memory: int = 2000
    """Most recent measurements kept per A2G station (older ones are forgotten)."""
    seed: int = 0
    """Seed of which links are measured and of their measurement noise."""
    change_threshold: float = 0.0
    """A measured residual within this many measurement-noise stds of 0 (each feature's own,
    ``ckm.*_noise``) is taken as noise and kept as 0: only a significant departure from the
    map corrects it (a change test). 0 keeps every residual as measured."""
    selection: Literal["random", "surprise", "coverage"] = "random"
    """Which links are measured: ``random`` (uniformly among the candidates), ``surprise``
    (the served UAVs whose achieved SINR, which link adaptation reports every slot anyway,
    departs most from the one the map predicted, in bit/s/Hz of log2(1 + SINR)) or
    ``coverage`` (the candidates where the kept measurements of that BS are sparsest: the
    least kernel weight at the UAV's position; MODEL.md "A map that ages")."""
    estimator: Literal["kernel", "nearest", "shadow"] = "kernel"
    """How the kept measurements correct a query: ``kernel`` (the residuals' Gaussian-kernel
    average of width ``bandwidth_m``, shrunk by ``prior_weight``), ``nearest`` (the nearest
    one's residual where it is within ``bandwidth_m``, else none: a shadow's edge stays
    sharp) or ``shadow`` (new buildings' shadows cast along the station's rays: a direct path
    measured ``shadow_threshold_db`` below the map's darkens the ray beyond it, any other
    clears the ray before it; only the direct path's power is corrected;
    :func:`sagin.ckm.refresh.shadow_factor`)."""
    shadow_threshold_db: float = SHADOW_THRESHOLD_DB
    """``estimator: shadow``: how far below the map's a measured direct path must arrive to be
    in a shadow [dB] (6 dB: far beyond the 0.5 dB measurement noise, well below a building's
    10-30 dB)."""
    links: Literal["serving", "any"] = "serving"
    """The candidate links: ``serving`` (a UAV served by an A2G BS measures that link) or
    ``any`` (a UAV in the air measures any A2G BS's link from its reference signals, as a
    cellular user measures its neighbour cells); one CSI acquisition per link measured
    either way."""

    def __post_init__(self) -> None:
        _require(
            self.selection in ("random", "surprise", "coverage"),
            "ckm.refresh.selection",
            f"must be 'random', 'surprise' or 'coverage', got {self.selection!r}",
        )
        _require(
            self.estimator in ("kernel", "nearest", "shadow"),
            "ckm.refresh.estimator",
            f"must be 'kernel', 'nearest' or 'shadow', got {self.estimator!r}",
        )
        _require(
            self.links in ("serving", "any"),
            "ckm.refresh.links",
            f"must be 'serving' or 'any', got {self.links!r}",
        )
        _require(
            not (self.selection == "surprise" and self.links == "any"),
            "ckm.refresh.selection",
            "surprise reads the achieved rate of a served link; with links: any use random "
            "or coverage",
        )
        _require(self.samples_per_slot >= 0, "ckm.refresh.samples_per_slot", "must be >= 0")
        _finite("ckm.refresh.change_threshold", self.change_threshold)
        _non_negative("ckm.refresh.change_threshold", self.change_threshold)
        _positive("ckm.refresh.bandwidth_m", self.bandwidth_m)
        _positive("ckm.refresh.prior_weight", self.prior_weight)
        _require(
            self.estimator != "nearest" or self.prior_weight == 1.0,
            "ckm.refresh.prior_weight",
            "the nearest estimator has no prior (leave it at 1.0)",
        )
        _positive("ckm.refresh.shadow_threshold_db", self.shadow_threshold_db)
        _require(
            self.estimator == "shadow" or self.shadow_threshold_db == SHADOW_THRESHOLD_DB,
            "ckm.refresh.shadow_threshold_db",
            f"only with estimator: shadow (it is {self.estimator!r})",
        )
        _require(
            self.estimator != "shadow" or self.change_threshold == 0.0,
            "ckm.refresh.change_threshold",
            "tests residuals, which the shadow estimator does not keep (it has "
            "shadow_threshold_db)",
        )
        _require(self.memory >= 1, "ckm.refresh.memory", f"must be >= 1, got {self.memory}")
        _require(self.seed >= 0, "ckm.refresh.seed", f"must be >= 0, got {self.seed}")


@dataclass(frozen=True)
class CKMConfig:
    """The channel knowledge map (Sec. III-A): measurement campaign, Kriging, stored grid."""

    layout: Literal["grid", "random"] = "grid"
    """Measurement locations: a regular grid over the area or uniform random points."""
    spacing_m: float = 12.5
    """Measurement grid spacing (``layout: grid``) [m]; 12.5 m gives 41 x 41 = 1681 points."""
    num_random_points: int = 1681
    """Number of measurement points for ``layout: random``."""
    gain_noise_db: float = 0.5
    """Std of the measurement noise on each path's power [dB]."""
    fraction_noise: float = 0.01
    """Std of the measurement noise on each path's power fraction."""
    length_noise_m: float = 1e-3
    """Std of the measurement noise on each path's excess length [m]."""
    direction_noise: float = 1e-3
    """Std of the noise on each component of the measured path directions."""
    variogram_model: Literal["gaussian", "spherical", "exponential", "linear", "power"] = "gaussian"
    """pykrige variogram model fitted to each feature; a failed fit falls back to spherical."""
    n_closest_points: int = 49
    """Neighbours used by each local ordinary-Kriging prediction."""
    map_spacing_m: float = 5.0
    """Spacing of the stored dense map; queries interpolate it (cubic spline) [m]."""
    cache_dir: str = "logs/ckm"
    """Folder of cached maps, keyed by the scenario and CKM hashes."""
    seed: int = 0
    """Seed of the measurement noise and random layouts."""
    refresh: RefreshConfig = field(default_factory=RefreshConfig)
    """The online refresh of the map's predictions (off by default)."""
    perfect: bool = False
    """A map without error, for evaluations (not in the paper; not in the map's hash): a
    CKM arm's queries read the true channel of the world in force, at no acquisition
    (:class:`sagin.ckm.csi.PerfectMapCSI`): what the map's knowledge of the world is worth
    to the policy. Not with the online refresh (nothing to correct)."""

    def __post_init__(self) -> None:
        _require(
            not (self.perfect and self.refresh.samples_per_slot > 0),
            "ckm.perfect",
            "a map without error has nothing to refresh: set ckm.refresh.samples_per_slot=0",
        )
        _positive("ckm.spacing_m", self.spacing_m)
        _require(self.num_random_points >= 4, "ckm.num_random_points", "must be >= 4")
        _non_negative("ckm.gain_noise_db", self.gain_noise_db)
        _non_negative("ckm.fraction_noise", self.fraction_noise)
        _non_negative("ckm.length_noise_m", self.length_noise_m)
        _non_negative("ckm.direction_noise", self.direction_noise)
        _require(self.n_closest_points >= 3, "ckm.n_closest_points", "must be >= 3")
        _positive("ckm.map_spacing_m", self.map_spacing_m)
        _require(bool(self.cache_dir), "ckm.cache_dir", "must not be empty")
        _require(self.seed >= 0, "ckm.seed", f"must be >= 0 (a NumPy seed), got {self.seed}")


@dataclass(frozen=True)
class AOConfig:
    """The AO baselines (Sec. V-B): per-slot alternating optimization with perfect CSI.

    The paper gives neither ``I_ao`` nor ``R``; the defaults are what fits 2 cores (MODEL.md).
    """

    iterations: int = 3
    """I_ao outer iterations per slot (heading, link and MA blocks in turn)."""
    restarts: int = 2
    """R restarts per slot: the first from the previous slot's decision, the rest random."""
    tolerance: float = 1e-6
    """Relative objective gain below which the outer iterations stop early."""
    seed: int = 0
    """Seed of the random restarts and of AO's own fast-fading draws."""
    objective: Literal["slot", "mission"] = "slot"
    """What each slot's optimization maximizes: ``slot``, the slot's own swarm SEE (bits over
    energy of the slot, the paper's per-slot AO); ``mission``, the mission's SEE so far with
    this slot added, ``(bits so far + slot bits) / (energy so far + slot energy)``: problem
    P1's ratio rather than a ratio of one slot (the same at slot 0)."""

    def __post_init__(self) -> None:
        _require(self.iterations >= 1, "ao.iterations", "must be >= 1")
        _require(self.restarts >= 1, "ao.restarts", "must be >= 1")
        _non_negative("ao.tolerance", self.tolerance)
        _require(self.seed >= 0, "ao.seed", f"must be >= 0 (a NumPy seed), got {self.seed}")


@dataclass(frozen=True)
class MADDPGConfig:
    """MADDPG-CSI (Sec. V-B, Lowe et al. 2017); the paper gives no hyperparameters (MODEL.md)."""

    actor_hidden: tuple[int, ...] = (128, 128)
    """Shared actor hidden layer widths (as the PPO actors)."""
    critic_hidden: tuple[int, ...] = (256, 256, 256)
    """Centralized Q-critic hidden layer widths (as the MAPPO critic)."""
    actor_learning_rate: float = 1e-4
    """Adam learning rate of the actor."""
    critic_learning_rate: float = 1e-3
    """Adam learning rate of the critic."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 0.01
    """Soft target-update rate."""
    buffer_size: int = 100_000
    """Replay capacity in swarm transitions (one slot of all UAVs each)."""
    batch_size: int = 256
    """B_batch transitions per gradient step."""
    learning_starts: int = 400
    """Swarm transitions collected before the first update."""
    train_freq: int = 1
    """Updates every ``train_freq`` slots or missions (``train_freq_unit``)."""
    train_freq_unit: Literal["slot", "mission"] = "mission"
    """``mission`` (default): the paper's complexity ``O(E B_batch U (C_actor + C_Q))``, one
    update per episode; ``slot``: DDPG's schedule, one update every slot, 40 per mission
    (MODEL.md, "MADDPG")."""
    gradient_steps: int = 1
    """Gradient steps per update."""
    gumbel_temperature: float = 1.0
    """Temperature of the Gumbel-softmax relaxation of every discrete head."""
    max_grad_norm: float = 0.5
    """Gradient clipping of actor and critic."""
    rank_feature: bool | None = None
    """MADDPG's own choice of the swarm-rank observation; None follows ``train.rank_feature``.
    The quick profile sets it false: MADDPG keeps the observation its results were measured
    with (MODEL.md)."""

    def __post_init__(self) -> None:
        _require(all(w >= 1 for w in self.actor_hidden), "maddpg.actor_hidden", "widths >= 1")
        _require(all(w >= 1 for w in self.critic_hidden), "maddpg.critic_hidden", "widths >= 1")
        _positive("maddpg.actor_learning_rate", self.actor_learning_rate)
        _positive("maddpg.critic_learning_rate", self.critic_learning_rate)
        _require(0 <= self.gamma <= 1, "maddpg.gamma", f"must be in [0, 1], got {self.gamma}")
        _require(0 < self.tau <= 1, "maddpg.tau", f"must be in (0, 1], got {self.tau}")
        _require(self.buffer_size >= 1, "maddpg.buffer_size", "must be >= 1")
        _require(self.batch_size >= 1, "maddpg.batch_size", "must be >= 1")
        _require(self.learning_starts >= 0, "maddpg.learning_starts", "must be >= 0")
        _require(self.train_freq >= 1, "maddpg.train_freq", "must be >= 1")
        _require(self.gradient_steps >= 1, "maddpg.gradient_steps", "must be >= 1")
        _positive("maddpg.gumbel_temperature", self.gumbel_temperature)
        _positive("maddpg.max_grad_norm", self.max_grad_norm)

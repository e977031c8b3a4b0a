"""The propagation model behind one interface (sagin.phy.channel_models.ChannelModel): the paper's
by default, a user's own by registration (examples/rayleigh_channel.py)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from sagin.ckm.csi import PerfectCSI
from sagin.ckm.map import map_key
from sagin.config import CHANNEL_MODELS, ConfigError, load_config
from sagin.env import EnvOptions, SwarmEnv
from sagin.env.actions import random_masked_actions
from sagin.phy import channel, channel_models, link
from sagin.phy.scenario import GBS, build_scenario

SMALL = ["scenario.uav.count=3", "scenario.channel.num_realizations=4"]


def _scenario(*overrides: str):
    return build_scenario(load_config("quick", overrides=[*SMALL, *overrides]).scenario)


class _Delegate:
    """The paper's model behind the interface, but not a PaperChannel: the general route."""

    def __init__(self) -> None:
        self.paper = channel_models.PaperChannel()

    def a2g_paths(self, scenario, bs, rx_positions_m):
        return self.paper.a2g_paths(scenario, bs, rx_positions_m)

    def fast_fading(self, rng, shape, scenario):
        return self.paper.fast_fading(rng, shape, scenario)


def test_the_paper_model_is_the_default_and_unknown_models_are_refused():
    sc = _scenario()
    assert isinstance(channel_models.channel_model(sc), channel_models.PaperChannel)
    # Refused when the configuration is loaded (every command line: exit 2, no run folder).
    with pytest.raises(ConfigError, match=r"scenario\.channel\.model: unknown channel model"):
        load_config("quick", overrides=["scenario.channel.model=nope"])

    with pytest.raises(ValueError, match="already registered"):
        channel_models.register_channel_model("paper", channel_models.PaperChannel())


@pytest.fixture
def paper_copy():
    """The paper's model registered once more, as ``paper-copy``, for one test."""
    channel_models.register_channel_model("paper-copy", _Delegate())
    yield "paper-copy"
    CHANNEL_MODELS.unregister("paper-copy")


def test_one_table_validates_configurations_and_gives_the_models(paper_copy):
    """A registered name is valid in a configuration at once, and names the object that
    was registered; an unregistered one is refused by both with the same message."""
    assert paper_copy in CHANNEL_MODELS.names()
    sc = _scenario(f"scenario.channel.model={paper_copy}")
    assert isinstance(channel_models.channel_model(sc), _Delegate)
    refused = (
        r"scenario\.channel\.model: unknown channel model 'nope'; registered: paper, paper-copy\b"
    )
    with pytest.raises(ConfigError, match=refused):
        load_config("quick", overrides=["scenario.channel.model=nope"])
    unvalidated = SimpleNamespace(config=SimpleNamespace(channel=SimpleNamespace(model="nope")))
    with pytest.raises(ConfigError, match=refused):
        channel_models.channel_model(unvalidated)


def test_a_model_behind_the_interface_reproduces_the_paper_channel(paper_copy):
    """Every route a model feeds (paths, fast fading, Eve's channel through its paths at her
    position, the link layer) gives the paper's numbers when the model is the paper's."""
    paper, copy = _scenario(), _scenario("scenario.channel.model=paper-copy")
    rng = np.random.default_rng(0)
    pos = rng.uniform(100.0, 400.0, (3, 2))
    ff_p = channel.draw_fast_fading(np.random.default_rng(1), paper)
    ff_c = channel.draw_fast_fading(np.random.default_rng(1), copy)
    np.testing.assert_array_equal(ff_p.uav, ff_c.uav)
    ge_p = channel.eve_channel(paper, ff_p.eve[0, 0])
    # sqrt(beta p_l) instead of sqrt(beta) sqrt(p_l)
    ge_c = channel.eve_channel(copy, ff_c.eve[0, 0])
    np.testing.assert_allclose(ge_c, ge_p, rtol=1e-12)
    ma = np.broadcast_to(paper.ma_nominal_m, (3, *paper.ma_nominal_m.shape))
    links = np.array([0, 1, 0])
    r_p = link.slot_secrecy_rates(paper, pos, links, ma, 0, ff_p, PerfectCSI(paper))
    r_c = link.slot_secrecy_rates(copy, pos, links, ma, 0, ff_c, PerfectCSI(copy))
    np.testing.assert_allclose(r_c.rate, r_p.rate, rtol=1e-9, atol=1e-12)
    # A map of another model is another map; the paper's keys stay as they were.
    assert map_key(copy) != map_key(paper)


def test_the_rayleigh_plugin_is_a_second_model():
    import examples.rayleigh_channel  # noqa: F401  (registers "rayleigh")

    paper, ray = _scenario(), _scenario("scenario.channel.model=rayleigh")
    pos = np.random.default_rng(0).uniform(100.0, 400.0, (5, 2))
    p, r = channel.a2g_paths(paper, GBS, pos), channel.a2g_paths(ray, GBS, pos)
    np.testing.assert_allclose(r.power.sum(-1), p.power.sum(-1), rtol=1e-12)  # same path loss
    np.testing.assert_allclose(r.power, r.power[..., :1].repeat(r.power.shape[-1], -1))
    np.testing.assert_array_equal(r.tx_directions, p.tx_directions)
    f = channel_models.channel_model(ray).fast_fading(np.random.default_rng(2), (200_000,), ray)
    assert abs(f.mean()) < 0.01 and abs(np.mean(abs(f) ** 2) - 1.0) < 0.01  # Rayleigh
    g = channel_models.channel_model(paper).fast_fading(np.random.default_rng(2), (200_000,), paper)
    assert abs(g.mean()) > 0.9  # the paper's Rician K = 10 dB: a strong specular part
    cfg = load_config("quick", overrides=[*SMALL, "scenario.channel.model=rayleigh"])
    env = SwarmEnv(cfg, EnvOptions(csi="perfect"))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(3):
        _, rewards, *_ = env.step(random_masked_actions(env.action_masks(), env.layout.nvec, rng))
        assert np.all(np.isfinite(rewards))
    assert map_key(ray) != map_key(paper)

"""The documentation's own code: the extending examples it shows (examples/custom_reward.py,
examples/heuristic_baseline.py) and the griffe extension that renders the API reference's reST
docstrings (docs/hooks/rst_docstrings.py)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from examples import custom_reward, heuristic_baseline
from sagin.config import load_config
from sagin.env.actions import random_masked_actions
from sagin.env.swarm import EnvOptions
from sagin.env.vec import SwarmVecEnv

ROOT = Path(__file__).resolve().parents[1]
TINY = ["scenario.uav.count=3", "scenario.channel.num_realizations=2"]


def _hook(name: str):
    """A module of docs/hooks/ (not a package: loaded from its file, as MkDocs does)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "docs" / "hooks" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _rst():
    return _hook("rst_docstrings")


def test_the_reward_wrapper_rewards_each_uav_its_secrecy_rate():
    vec = custom_reward.SecrecyRateReward(
        SwarmVecEnv(load_config("quick", overrides=TINY), EnvOptions(csi="perfect"))
    )
    vec.reset()
    rng = np.random.default_rng(0)
    for _ in range(3):
        masks = np.stack(vec.env_method("action_masks"))
        actions = random_masked_actions(masks, vec.get_attr("layout")[0].nvec, rng)
        _, rewards, _, infos = vec.step(actions)
        assert rewards.dtype == np.float32 and rewards.shape == (3,)
        np.testing.assert_allclose(rewards, [i["secrecy_rate_bps_hz"] for i in infos], rtol=1e-6)


@pytest.mark.slow
def test_mappo_trains_on_the_custom_reward():
    model = custom_reward.main(["--missions", "1", *(x for s in TINY for x in ("--set", s))])
    assert model.num_timesteps == 40 * 3


def test_the_heuristic_baseline_example_beats_random():
    scores = heuristic_baseline.main(["--episodes", "2", "--set", "scenario.uav.count=3"])
    assert scores["goal-and-gain"] > scores["random masked"] > 0


def test_rst_simple_tables_become_markdown_tables_with_continuation_lines():
    text = """Intro.

=========  ==========================
name       meaning
=========  ==========================
``a``      first line
           continued, :class:`~x.y.Z`
b          two | bars
=========  ==========================
After."""
    out = _rst().convert_tables(text)
    assert out.split("\n") == [
        "Intro.",
        "",
        "| name | meaning |",
        "| --- | --- |",
        "| ``a`` | first line continued, :class:`~x.y.Z` |",
        r"| b | two \| bars |",
        "",
        "After.",
    ]


def test_rst_headerless_tables_get_an_empty_header():
    out = _rst().convert_tables("====  ====\nx     y\n====  ====")
    assert out.split("\n") == ["|  |  |", "| --- | --- |", "| x | y |"]


@pytest.mark.parametrize(
    ("role", "identifier", "title"),
    [
        (":class:`~sagin.env.swarm.SwarmEnv`", "sagin.env.swarm.SwarmEnv", "SwarmEnv"),
        (":func:`sagin.phy.link.serve_users`", "sagin.phy.link.serve_users",
         "sagin.phy.link.serve_users"),
        (":mod:`.map`", "pkg.map", "map"),
        (":func:`linalg.psd_solve\n    <sagin.phy.linalg.psd_solve>`", "sagin.phy.linalg.psd_solve",
         "linalg.psd_solve"),
    ],
)  # fmt: skip
def test_sphinx_roles_become_optional_cross_references(role, identifier, title):
    def resolve(name: str) -> str:
        return "pkg" + name if name.startswith(".") else name

    out = _rst().convert_roles(f"see {role}.", resolve)
    assert out == (
        f'see <autoref identifier="{identifier}" optional><code>{title}</code></autoref>.'
    )
    assert _rst().convert_roles(role) == f"`{title}`"


def test_links_out_of_docs_become_repository_paths_on_the_site():
    rewrite = _hook("repo_links").rewrite_outside_links
    text = (
        "data in [`results/ao-budget/swarm20/`](../results/ao-budget/swarm20/), "
        "see [the model](MODEL.md#energy), [a figure](../results/x/a.png) and "
        "[SB3](https://stable-baselines3.readthedocs.io) ![img](img/a.png)"
    )
    out = rewrite(text, "RESULTS.md")
    assert "`results/ao-budget/swarm20/` (in the repository)" in out
    assert "[the model](MODEL.md#energy)" in out  # inside docs: MkDocs checks it
    assert "a figure (`results/x/a.png` in the repository)" in out
    assert "[SB3](https://stable-baselines3.readthedocs.io)" in out
    assert "![img](img/a.png)" in out
    # a page one folder down climbs two levels to leave docs/
    out = rewrite("[t](../../README.md)", "reference/env.md")
    assert out == "t (`README.md` in the repository)"
    assert rewrite("[t](../MODEL.md)", "reference/env.md") == "[t](../MODEL.md)"

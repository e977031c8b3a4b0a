"""SwarmEnv at the paper's size (U = 20, N = 40, N_ff = 2), marked slow.

Constraints are checked independently of the environment's own counters (see ``envcheck.py``).
"""

from __future__ import annotations

import numpy as np
import pytest

# pytest puts tests/ on sys.path (rootdir conftest, no package).
from envcheck import (
    CHEAP,
    FAST,
    area_centre,
    make_env,
    random_policy,
    run_episode,
    steer,
)

from sagin.env.swarm import SwarmEnv
from sagin.phy.scenario import GBS

# --------------------------------------------------------------------------------------
# Paper-size runs (U = 20, N = 40, N_ff = 2)
# --------------------------------------------------------------------------------------


def paper_env(fast: tuple[str, ...] = FAST, **options) -> SwarmEnv:
    return make_env(profile="paper", fast=fast, **options)


@pytest.mark.slow
def test_paper_size_random_policy():
    env = paper_env()
    assert env.num_agents == 20 and env.num_slots == 40
    run_episode(env, random_policy(2026), seed=2026)


@pytest.mark.slow
def test_paper_size_everyone_to_the_centre_on_the_gbs():
    """20 UAVs converge on the area centre and all ask the GBS (C = 8): capacity binds, the
    collision resolver works; every constraint holds."""
    env = paper_env(fast=CHEAP)
    chk = run_episode(env, steer(area_centre, random_policy(1), link=GBS), seed=1)
    assert chk.overrides["collision"] > 0 and chk.overrides["link"] > 0
    assert max(int(np.sum(links == GBS)) for links in chk.links) == 8


@pytest.mark.slow
def test_paper_size_nolink_and_notra():
    env = paper_env(link="gbs", trajectory="straight")
    chk = run_episode(env, random_policy(3), seed=3)
    for links in chk.links:
        assert np.sum(links == GBS) == 8 and np.sum(links < 0) == 12

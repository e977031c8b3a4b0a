"""The swarm's TensorBoard scalars: every finished mission counts, however many per update."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
from stable_baselines3.common.logger import Logger

from policies.callbacks import SwarmMetricsCallback


def _mission_end(see: float, seed: int) -> list[dict]:
    ep = {"see_swarm_bpj": see, "see_per_uav_bpj": see / 2, "r": see / 100, "seed": seed,
          "energy_j_total": 10.0, "overrides": {"link": 1}}  # fmt: skip
    info = {"secrecy_rate_bps_hz": 3.0, "link_shares": {"GBS": 0.5}, "episode": ep,
            "violations": {}}  # fmt: skip
    return [info, dict(info)]


def _callback() -> tuple[SwarmMetricsCallback, Logger]:
    logger = Logger(folder=None, output_formats=[])
    cb = SwarmMetricsCallback()
    cb.model = SimpleNamespace(logger=logger)  # BaseCallback.logger reads model.logger
    return cb, logger


def test_two_missions_in_one_rollout_are_logged_as_their_mean():
    cb, logger = _callback()
    for see, seed in ((60_000.0, 7), (70_000.0, 8)):
        cb.locals = {"infos": _mission_end(see, seed)}
        cb._on_step()
    assert logger.name_to_value["swarm/see_bpj"] == pytest.approx(65_000.0)
    assert logger.name_to_value["swarm/episode_return"] == pytest.approx(650.0)
    assert logger.name_to_value["swarm/mission_seed"] == 8  # the last mission's


def test_one_mission_per_rollout_logs_its_value_exactly():
    cb, logger = _callback()
    cb.locals = {"infos": _mission_end(71_234.567, 3)}
    cb._on_step()
    assert logger.name_to_value["swarm/see_bpj"] == 71_234.567
    assert logger.name_to_value["swarm/secrecy_rate_bps_hz"] == 3.0


def test_ctrl_c_is_deferred_to_the_next_step_and_a_second_one_is_immediate():
    import os
    import signal

    from policies.callbacks import DeferredInterrupt

    cb = DeferredInterrupt()
    before = signal.getsignal(signal.SIGINT)
    cb._on_training_start()
    try:
        os.kill(os.getpid(), signal.SIGINT)  # lands anywhere: only a flag
        assert cb.requested
        with pytest.raises(KeyboardInterrupt):
            cb._on_step()  # the next step raises, in Python code
        assert signal.getsignal(signal.SIGINT) is before  # and the old handler is back
    finally:
        cb._restore()
    cb = DeferredInterrupt()
    cb._on_training_start()
    try:
        os.kill(os.getpid(), signal.SIGINT)
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)  # a second Ctrl-C interrupts at once
    finally:
        cb._restore()
    assert signal.getsignal(signal.SIGINT) is before

"""Figures of :mod:`sagin.plots.render`: valid PNGs from a tiny episode; clear errors on bad
input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sagin.config import load_config
from sagin.env import EnvOptions, SwarmEnv
from sagin.env.actions import random_masked_actions
from sagin.phy.scenario import GBS
from sagin.plots.coverage import coverage_map, sky_tracks_deg
from sagin.plots.render import (
    plot_ma_positions,
    plot_scenario,
    plot_trajectories,
    render_episode,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MIN_PNG_BYTES = 20_000
GRID = 21  # coverage grid points per axis: enough to draw, cheap to compute
NUM_STEPS = 8


@pytest.fixture(scope="module")
def env() -> SwarmEnv:
    """Quick profile, 3 UAVs, 2 fast-fading realizations, after a short random masked episode."""
    cfg = load_config(
        "quick", overrides=["scenario.uav.count=3", "scenario.channel.num_realizations=2"]
    )
    e = SwarmEnv(cfg, EnvOptions(csi="perfect"))
    e.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(NUM_STEPS):
        e.step(random_masked_actions(e.action_masks(), e.layout.nvec, rng))
    return e


def _assert_png(path: Path) -> None:
    data = Path(path).read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path} is not a PNG"
    assert len(data) > MIN_PNG_BYTES, f"{path} is only {len(data)} bytes"


def _saved(monkeypatch) -> list[dict]:
    """What each figure holds when render saves it (render clears it afterwards)."""
    from sagin.plots import render

    seen: list[dict] = []
    save = render.style.save

    def keep(fig, path):
        seen.append(
            {
                "axes": [(ax.get_title(), ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes],
                "legends": [t.get_text() for leg in fig.legends for t in leg.get_texts()],
                "suptitle": fig._suptitle.get_text() if fig._suptitle else "",
            }
        )
        return save(fig, path)

    monkeypatch.setattr(render.style, "save", keep)
    return seen


def test_plot_scenario(env: SwarmEnv, tmp_path: Path, monkeypatch) -> None:
    seen = _saved(monkeypatch)
    out = plot_scenario(env.scenario, tmp_path / "sub" / "scenario.png", grid_points_per_axis=GRID)
    assert out == tmp_path / "sub" / "scenario.png"
    _assert_png(out)
    (fig,) = seen
    labels = {x for t in fig["axes"] for x in t}
    assert "x (east) [m]" in labels and "y (north) [m]" in labels
    for name in ("GBS (25 m)", "ABS (25 m)", "UAV start", "UAV goal"):
        assert any(entry.startswith(name) for entry in fig["legends"]), fig["legends"]
    assert any(entry.startswith("Eve") for entry in fig["legends"])


def test_plot_trajectories(env: SwarmEnv, tmp_path: Path, monkeypatch) -> None:
    """Per-UAV labels at both ends, slot markers and their legend entry, the title given and
    the boresight arrows explained."""
    from sagin.plots import render

    seen = {}
    save = render.style.save

    def keep(fig, path):  # what the figure holds when saved (render clears it afterwards)
        ax = fig.axes[0]
        seen.update(
            title=ax.get_title(),
            labels=(ax.get_xlabel(), ax.get_ylabel()),
            texts=[t.get_text() for t in ax.texts],
            legend=[t.get_text() for t in ax.get_legend().get_texts()],
            world=[t.get_text() for leg in fig.legends for t in leg.get_texts()],
        )
        return save(fig, path)

    monkeypatch.setattr(render.style, "save", keep)
    out = plot_trajectories(
        env.scenario, env.history(), tmp_path / "traj.png", title="X: mission 7", slot_every=4
    )
    _assert_png(out)
    assert out.with_suffix(".pdf").is_file()
    assert seen["title"] == "X: mission 7"
    assert seen["labels"] == ("x (east) [m]", "y (north) [m]")
    u = env.scenario.num_uavs
    assert all(seen["texts"].count(str(i)) == 2 for i in range(u))  # start and end of each UAV
    assert "slot 4" in seen["texts"] and "slot 8" in seen["texts"]
    assert "every 4th slot (dots: each slot)" in seen["legend"]
    assert "BS boresight (antenna array broadside)" in seen["world"]
    with pytest.raises(ValueError, match="slot_every"):
        plot_trajectories(env.scenario, env.history(), tmp_path / "t.png", slot_every=0)


@pytest.mark.parametrize("num_configs", [1, 4])
def test_plot_ma_positions(env: SwarmEnv, tmp_path: Path, num_configs: int, monkeypatch) -> None:
    seen = _saved(monkeypatch)
    ma = env.history()["ma_positions_m"][:, 0]  # (n+1, M, 2) of UAV 0
    after = ma[1] if num_configs == 1 else list(ma[1 : 1 + num_configs])
    labels = None if num_configs == 1 else [f"slot {i}" for i in range(1, 1 + num_configs)]
    out = plot_ma_positions(env.scenario, ma[0], after, tmp_path / "ma.png", labels, uav=0)
    _assert_png(out)
    (fig,) = seen
    assert len(fig["axes"]) == num_configs
    assert all(xlabel == "x [λ]" for _, xlabel, _ in fig["axes"])
    assert fig["axes"][0][2] == "y [λ]"
    if labels:
        assert [t.split("\n")[0] for t, _, _ in fig["axes"]] == labels
    assert fig["suptitle"].startswith("MA positions of UAV 0")
    assert fig["legends"] == [
        "candidate grid", "shift candidates (array centre)", "before (nominal)", "after"
    ]  # fmt: skip


def test_render_episode(env: SwarmEnv, tmp_path: Path) -> None:
    figs = render_episode(env, tmp_path, grid_points_per_axis=GRID)
    assert [p.name for p in figs] == ["scenario.png", "trajectories.png", "ma_positions.png"]
    for p in figs:
        _assert_png(p)


def test_coverage_map_near_gbs(env: SwarmEnv) -> None:
    """Right under the GBS, the GBS is the best BS, and SNRs are finite for the A2G BSs."""
    sc = env.scenario
    cov = coverage_map(sc, grid_points_per_axis=GRID)
    assert cov.snr_db.shape == (sc.num_bs, GRID, GRID)
    assert np.all(np.isfinite(cov.snr_db[:2]))
    gx, gy = sc.a2g_positions_m[GBS, :2]
    i, j = np.argmin(np.abs(cov.y_m - gy)), np.argmin(np.abs(cov.x_m - gx))
    assert cov.best_bs[i, j] == GBS


def test_sky_tracks_shape(env: SwarmEnv) -> None:
    sc = env.scenario
    az, el = sky_tracks_deg(sc)
    assert az.shape == el.shape == sc.sat_positions_m.shape[:2]
    assert np.all((az >= 0) & (az < 360)) and np.all(np.abs(el) <= 90)


BAD_HISTORIES = {
    "missing key": (lambda h: {"positions_m": h["positions_m"]}, "no 'links'"),
    "3-D positions": (
        lambda h: {**h, "positions_m": np.pad(h["positions_m"], ((0, 0), (0, 0), (0, 1)))},
        "(n+1, U, 2)",
    ),
    "wrong U": (lambda h: {**h, "positions_m": h["positions_m"][:, :2]}, "U = 3"),
    "one instant": (
        lambda h: {**h, "positions_m": h["positions_m"][:1], "links": h["links"][:0]},
        "n >= 1",
    ),
    "links too short": (
        lambda h: {**h, "links": h["links"][:-1]},
        "history['links'] must have shape (n, U) = (8, 3)",
    ),
    "float links": (lambda h: {**h, "links": h["links"].astype(float)}, "integers"),
    "link index": (lambda h: {**h, "links": np.full_like(h["links"], 9)}, "in -1..3"),
}


@pytest.mark.parametrize("case", sorted(BAD_HISTORIES))
def test_plot_trajectories_rejects_bad_history(env: SwarmEnv, tmp_path: Path, case: str) -> None:
    make_bad, message = BAD_HISTORIES[case]
    with pytest.raises(ValueError) as err:
        plot_trajectories(env.scenario, make_bad(env.history()), tmp_path / "bad.png")
    assert message in str(err.value)
    assert not (tmp_path / "bad.png").exists()


def test_plot_ma_positions_rejects_bad_shapes(env: SwarmEnv, tmp_path: Path) -> None:
    sc = env.scenario
    nom = sc.ma_nominal_m
    with pytest.raises(ValueError, match=r"ma_before_m must have shape \(M, 2\) with M = 4"):
        plot_ma_positions(sc, nom[:3], nom, tmp_path / "a.png")
    with pytest.raises(ValueError, match=r"ma_after_m must have shape \(M, 2\) or \(K, M, 2\)"):
        plot_ma_positions(sc, nom, nom[None, None], tmp_path / "b.png")
    with pytest.raises(ValueError, match="one entry per configuration"):
        plot_ma_positions(sc, nom, [nom, nom], tmp_path / "c.png", labels=["only one"])


def test_render_episode_needs_steps(tmp_path: Path) -> None:
    cfg = load_config(
        "quick", overrides=["scenario.uav.count=3", "scenario.channel.num_realizations=2"]
    )
    e = SwarmEnv(cfg, EnvOptions(csi="perfect"))
    with pytest.raises(ValueError, match="call reset"):
        render_episode(e, tmp_path)
    e.reset(seed=0)
    with pytest.raises(ValueError, match="no steps yet"):
        render_episode(e, tmp_path)

"""The experiment figures: paper names, units and legends, PNG and PDF."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib import pyplot as plt

from sagin.names import display_name, figure_name
from sagin.plots import experiments as figures
from sagin.stats import Band


def test_paper_names():
    assert display_name("mappo-rbhr-ckm") == "MAPPO-RBHR-CKM (proposed)"
    assert display_name("ao-joint-csi") == "AO-Joint-CSI"
    assert display_name("N_sh=9") == "N_sh = 9"
    assert display_name("lr=1e-3") == "learning rate = 1e-3"
    assert display_name("my-arm") == "my-arm"
    assert figure_name("Fig. fig4") == "Fig. 4" and figure_name("Fig. fig5c") == "Fig. 5c"
    assert figure_name("Table csi_overhead2") == "Table csi_overhead2"


@pytest.fixture
def kept(monkeypatch):
    """The figures the functions draw, kept open for inspection."""
    figs: list = []
    close = plt.close
    monkeypatch.setattr(figures.plt, "close", figs.append)
    yield figs
    for f in figs:
        close(f)


def _rows():
    return [
        {"label": "mappo-rbhr-ckm", "kind": "learned", "seeds": 3, "see_mean_bpj": 122_000.0,
         "see_ci95_bpj": 5_000.0},
        {"label": "ao-joint-csi", "kind": "ao", "seeds": 3, "see_mean_bpj": 120_000.0,
         "see_ci95_bpj": 400.0},
    ]  # fmt: skip


def test_curves_figure_has_units_legend_and_both_formats(tmp_path, kept):
    x = np.arange(0.0, 100.0, 10.0)
    band = Band(x, 1e5 + 100 * x, np.full_like(x, 500.0), np.full(len(x), 3))
    bands = {("mappo-rbhr-ckm", "eval_see_bpj"): band, ("mappo-rbhr-ckm", "train_see_bpj"): band}
    png = figures.curves_figure(bands, _rows(), tmp_path / "c.png", "Fig. 4: t", ("ao",))
    assert png.stat().st_size > 10_000 and png.with_suffix(".pdf").stat().st_size > 1_000
    (fig,) = kept
    assert [ax.get_ylabel() for ax in fig.axes] == ["SEE [bit/J]", "SEE [bit/J]"]
    assert all(ax.get_xlabel() == "training episode" for ax in fig.axes)
    legend = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert legend == ["MAPPO-RBHR-CKM (proposed)", "AO-Joint-CSI"]
    ticks = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert any(t.endswith(" k") for t in ticks), ticks  # SI prefixes, not 100000


def test_final_figure_is_points_with_intervals_named_as_in_the_paper(tmp_path, kept):
    png = figures.final_figure(_rows(), tmp_path / "f.png", "Fig. 4", ("ao",))
    assert png.with_suffix(".pdf").is_file()
    (fig,) = kept
    (ax,) = fig.axes
    assert ax.get_xlabel() == "final SEE [bit/J]"
    names = [t.get_text() for t in ax.get_yticklabels()]
    # top to bottom as the summary lists them
    assert names == ["MAPPO-RBHR-CKM (proposed) (3 seeds)", "AO-Joint-CSI (3 seeds)"]
    lo = ax.get_xlim()[0]
    assert lo > 100_000  # fits the values: a 2 % difference is visible, not squashed at zero
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        "learned",
        "optimization / heuristic",
    ]


def test_plots_cli_rebuilds_an_experiment_folder_from_its_runs(tmp_path):
    """``python -m sagin.plots FOLDER`` reads arms and seeds from the runs' done.json."""
    import shutil
    from pathlib import Path

    from sagin.plots.__main__ import main

    src = Path(__file__).resolve().parents[1] / "results" / "compare" / "swarm20-beta0"
    root = tmp_path / "exp"
    shutil.copytree(src, root)
    before = (root / "results" / "summary.md").read_text()
    shutil.rmtree(root / "results")
    assert main([str(root)]) == 0
    assert (root / "results" / "summary.md").read_text() == before
    assert (root / "results" / "compare_final.pdf").is_file()
    assert main([str(tmp_path / "nothing")]) == 2


def test_sweep_figure_is_see_against_the_swept_value(tmp_path, kept):
    rows = [
        {"label": f"lr={v}", "kind": "learned", "seeds": 2, "see_mean_bpj": m,
         "see_ci95_bpj": 900.0}
        for v, m in (("1e-3", 104_000.0), ("3e-4", 103_000.0), ("1e-4", 101_000.0))
    ]  # fmt: skip
    rows.append({"label": "lr=3e-5", "kind": "learned", "seeds": 0,
                 "see_mean_bpj": float("nan"), "see_ci95_bpj": float("nan")})  # fmt: skip
    png = figures.sweep_figure(rows, tmp_path / "s.png", "Fig. 5a: Impact of the learning rate")
    assert png.with_suffix(".pdf").is_file()
    (fig,) = kept
    (ax,) = fig.axes
    assert ax.get_xlabel() == "learning rate" and ax.get_xscale() == "log"
    assert ax.get_ylabel() == "final SEE [bit/J]"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["0.0001", "0.0003", "0.001"]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["MAPPO-RBHR-CKM (2 seeds)"]
    with pytest.raises(ValueError, match="no finished sweep arm"):
        figures.sweep_figure(rows[3:], tmp_path / "t.png", "x")


def test_pdf_figures_are_reproducible(tmp_path):
    a = figures.final_figure(_rows(), tmp_path / "a.png", "Fig. 4", ("ao",))
    b = figures.final_figure(_rows(), tmp_path / "b.png", "Fig. 4", ("ao",))
    assert a.with_suffix(".pdf").read_bytes() == b.with_suffix(".pdf").read_bytes()
    assert a.read_bytes() == b.read_bytes()


def test_training_figure_has_three_labelled_panels(tmp_path, kept):
    x = np.arange(0.0, 100.0, 10.0)
    band = Band(x, 1e5 + x, np.full_like(x, 50.0), np.full(len(x), 3))
    metrics = ("episode_return", "train_see_bpj", "value_loss", "eval_see_bpj")
    bands = {("mappo-rbhr-ckm", m): band for m in metrics}
    png = figures.training_figure(bands, tmp_path / "t.png", "Fig. 3: Training")
    assert png.with_suffix(".pdf").is_file()
    (fig,) = kept
    assert [ax.get_ylabel() for ax in fig.axes] == [
        "episode return (mean over UAVs)", "SEE [bit/J]", "critic loss"
    ]  # fmt: skip
    assert all(ax.get_xlabel() == "training episode" for ax in fig.axes)
    assert [t.get_text() for t in fig.axes[1].get_legend().get_texts()] == [
        "MAPPO-RBHR-CKM (proposed) (training)",
        "MAPPO-RBHR-CKM (proposed) (evaluation, true channel)",
    ]
    assert fig._suptitle.get_text() == "Fig. 3: Training (mean, 95 % CI over seeds)"

"""The experiments package: registry vs the paper, resume semantics, statistics, outputs,
backends (in-process, local processes, Ray on a one-CPU local instance). Tiny budgets:
2 UAVs, 2 fast-fading realizations, 1-2 training missions."""

from __future__ import annotations

import csv
import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import stats
from torch import nn

from sagin.config import load_config, to_dict
from sagin.env.missions import TEST_SEED
from sagin.experiments import (
    EXPERIMENTS,
    LocalBackend,
    RunResult,
    RunSpec,
    execute_run,
    is_finished,
    run_experiment,
)
from sagin.experiments.__main__ import main as cli
from sagin.experiments.configs import config_drift, resolved_config
from sagin.experiments.driver import MixedRunError
from sagin.experiments.measure import count_multiplications
from sagin.experiments.methods import is_baseline
from sagin.experiments.registry import STRONGEST_AO, Arm, Experiment
from sagin.experiments.runfiles import read_evaluation
from sagin.experiments.runner import write_json_atomic
from sagin.stats import band, moving_average

# A coarse channel knowledge map (121 samples, a 25 m map): each subprocess builds its own
# map in its temporary folder, and the default 1681-sample map costs about a minute per test.
TINY = (
    "scenario.uav.count=2",
    "scenario.channel.num_realizations=2",
    "train.batch_size=40",
    "train.n_epochs=2",
    "train.episodes=2",
    "train.episodes_per_update=1",
    "ckm.spacing_m=50",
    "ckm.map_spacing_m=25",
)
TRAIN_ARGS = ("--eval-every", "1", "--eval-episodes", "1")
PNG = b"\x89PNG\r\n\x1a\n"


def _experiment(*arms: Arm, output: str = "curves", **kw) -> Experiment:
    return Experiment("tiny", "Fig. t", "tiny", lambda profile: arms, output, **kw)  # type: ignore[arg-type]


def _specs(exp: Experiment, seeds: int = 1, eval_episodes: int = 2) -> list[RunSpec]:
    specs = exp.runs("quick", seeds, extra_overrides=TINY, train_args=TRAIN_ARGS)
    return [s._replace(eval_episodes=eval_episodes) for s in specs]


def _png(path: Path) -> bool:
    return path.read_bytes()[:8] == PNG


# ---------------------------------------------------------------------------- registry


def test_registry_matches_the_paper():
    labels = {name: [a.label for a in e.arms("paper")] for name, e in EXPERIMENTS.items()}
    assert labels["compare"] == [
        "mappo-rbhr-ckm", "mappo-rbhr-ckm-bc", "mappo-rbhr-csi", "ippo-csi",
        "maddpg-csi-per-episode", "maddpg-csi-per-slot", "ao-joint-csi", "ao-fpa-csi", "ao-gn-csi",
        "ao-straight-csi",
        "greedy-ckm", "bound-greedy-ckm",
    ]  # fmt: skip
    assert labels["ablation"] == [
        "mappo-rbhr-csi", "mappo-hr-csi", "mappo-rb-csi",
        "mappo-rbhr-csi-notra", "mappo-rbhr-csi-noma", "mappo-rbhr-csi-nolink",
    ]  # fmt: skip
    assert labels["sweep-lr"] == ["lr=1e-3", "lr=3e-4", "lr=1e-4", "lr=3e-5"]
    assert "N_ff=100" in labels["sweep-ff"] and "N_ff=16" in [
        a.label for a in EXPERIMENTS["sweep-ff"].arms("quick")
    ]
    assert labels["sweep-shifts"] == ["N_sh=1", "N_sh=4", "N_sh=9", "N_sh=16", "N_sh=25"]
    assert labels["training"] == ["mappo-rbhr-ckm"]
    # the headline: the learners against AO at its strongest measured budget, its default and
    # its smallest, and the first arm (the one P(improvement) is of) is the proposed method
    strongest = "ao-joint-csi:R{}xI{}".format(*STRONGEST_AO)
    assert labels["headline"][0] == "mappo-rbhr-ckm"
    assert {strongest, "ao-joint-csi", "ao-joint-csi:R1xI1"} <= set(labels["headline"])
    assert EXPERIMENTS["headline"].reference == strongest
    # Table online_complexity's and Table csi_overhead2's rows, in the paper's order.
    assert labels["complexity"] == [
        "mappo-rbhr-ckm", "ippo-csi", "maddpg-csi",
        "ao-joint-csi", "ao-straight-csi", "ao-gn-csi", "ao-fpa-csi",
    ]  # fmt: skip
    assert labels["overhead"] == [
        "mappo-rbhr-ckm", "mappo-rbhr-csi", "ao-joint-csi", "ao-fpa-csi",
        "ao-gn-csi", "ao-straight-csi", "ippo-csi", "maddpg-csi",
    ]  # fmt: skip
    from sagin.variants import VARIANTS

    for e in EXPERIMENTS.values():
        for arm in e.arms("quick"):
            assert is_baseline(arm.kind) or arm.variant in VARIANTS, arm
    # The sweeps are of the proposed method, each value a valid configuration.
    for arm in EXPERIMENTS["ao-budget"].arms("quick"):  # every budget a valid configuration
        load_config("quick", overrides=list(arm.overrides))
    for name in ("sweep-lr", "sweep-ff", "sweep-shifts"):
        for arm in EXPERIMENTS[name].arms("quick"):
            assert arm.variant == "mappo-rbhr-ckm"
            load_config("quick", overrides=list(arm.overrides))


def test_runs_cross_arms_and_seeds():
    compare = EXPERIMENTS["compare"]
    specs = compare.runs("quick")  # quick: train.num_seeds = 3
    assert len(specs) == 12 * 3 and len({s.run_name for s in specs}) == len(specs)
    assert {s.seed for s in specs} == {0, 1, 2}
    assert all(s.profile == "quick" and s.eval_episodes == 10 for s in specs)
    assert len(compare.runs("paper", seeds=2)) == 24
    assert [s.run_name for s in compare.runs("quick", 1, only=("ippo-csi",))] == ["ippo-csi__s0"]
    sweep = EXPERIMENTS["sweep-lr"].runs("quick", 1)
    assert sweep[0].overrides[-1] == "train.learning_rate=1e-3"
    assert sweep[0].run_name == "lr-1e-3__s0"
    table = EXPERIMENTS["complexity"].runs("paper", seeds=5)
    assert len(table) == 7 and all(s.seed == 0 and "train.episodes=1" in s.overrides for s in table)
    with pytest.raises(ValueError, match="no arm"):
        compare.runs("quick", 1, only=("nope",))


# ---------------------------------------------------------------------------- statistics


def test_band_is_mean_and_student_t_ci_over_seeds():
    x = np.array([1.0, 2.0, 3.0])
    rows = [(x, np.array([1.0, 2.0, 10.0])), (x, np.array([3.0, 4.0, np.nan])),
            (np.array([1.0, 2.0]), np.array([5.0, 6.0]))]  # fmt: skip
    b = band(x, rows)
    np.testing.assert_allclose(b.mean, [3.0, 4.0, 10.0])
    np.testing.assert_array_equal(b.n, [3, 3, 1])
    half = stats.t.ppf(0.975, 2) * 2.0 / math.sqrt(3)  # std of (1, 3, 5) is 2
    np.testing.assert_allclose(b.half, [half, half, 0.0])
    np.testing.assert_allclose(moving_average(np.array([1.0, 3.0, np.nan, 5.0]), 2), [1, 2, 3, 5])


def test_multiplications_counted_on_the_modules_that_run():
    used = nn.Sequential(nn.Linear(3, 4), nn.Tanh(), nn.Linear(4, 5))
    unused = nn.Linear(7, 7)
    import torch

    n = count_multiplications([used, unused], lambda: used(torch.zeros(2, 3)))
    assert n == 2 * (3 * 4 + 4 * 5)


# ---------------------------------------------------------------------------- resume


def _fake_execute(calls: list[str]):
    def execute(spec: RunSpec, root: str, cwd: str | None = None) -> RunResult:
        calls.append(spec.run_name)
        run = Path(root) / spec.run_name
        run.mkdir(parents=True, exist_ok=True)
        if spec.kind != "probe":  # a finished run has its evaluation (records.load_runs)
            (run / "evaluation").mkdir(exist_ok=True)
            (run / "evaluation" / "evaluation.csv").write_text("policy,seed,see_bpj\nx,1,1.0\n")
        write_json_atomic(run / "done.json", {"spec": spec._asdict(), "wall_s": 0.0})
        return RunResult(spec.run_name, True, 0.0)

    return execute


def test_finished_runs_are_skipped_and_partial_ones_redone(tmp_path):
    exp = _experiment(Arm("a", "mappo-rbhr-csi", "probe"), Arm("b", "mappo-rb-csi", "probe"))
    specs = _specs(exp, seeds=2)
    calls: list[str] = []
    run_experiment(exp, specs, tmp_path, LocalBackend(0), "quick", _fake_execute(calls), False)
    assert sorted(calls) == ["a__s0", "a__s1", "b__s0", "b__s1"]
    calls.clear()
    (tmp_path / "b__s1" / "done.json").unlink()  # interrupted before its marker
    report = run_experiment(
        exp, specs, tmp_path, LocalBackend(0), "quick", _fake_execute(calls), False
    )
    assert calls == ["b__s1"] and len(report.skipped) == 3
    # A finished folder of another spec is refused, not silently reused.
    other = [s._replace(overrides=(*s.overrides, "train.gamma=0.9")) for s in specs]
    with pytest.raises(MixedRunError, match="another spec"):
        run_experiment(exp, other, tmp_path, LocalBackend(0), "quick", _fake_execute(calls))


def test_identical_runs_are_reused_across_experiments(tmp_path):
    arm = Arm("a", "mappo-rbhr-csi", "probe")
    first, second = _experiment(arm), _experiment(arm, Arm("b", "mappo-rb-csi", "probe"))
    second = Experiment("other", *[getattr(second, f) for f in ("paper_ref", "title", "arms",
                                                                  "output")])  # fmt: skip
    calls: list[str] = []
    for exp in (first, second):
        run_experiment(
            exp, _specs(exp), tmp_path / exp.name / "quick", LocalBackend(0), "quick",
            _fake_execute(calls), False, experiments_dir=tmp_path,
        )  # fmt: skip
    assert calls == ["a__s0", "b__s0"]  # "a" of "other" is the copy of "tiny"'s
    done = json.loads((tmp_path / "other" / "quick" / "a__s0" / "done.json").read_text())
    assert done["spec"]["experiment"] == "other" and done["reused_from"].endswith("a__s0")


def test_a_run_with_its_own_timings_or_extra_evaluations_is_not_reused(tmp_path):
    """What the configuration does not show refuses a copy: a serial experiment's timings,
    and a run's extra (transfer) evaluation folders, on either side."""
    arm = Arm("a", "mappo-rbhr-csi", "probe")

    def experiment(name: str, **kw) -> Experiment:
        return Experiment(name, "Fig. x", name, lambda profile: (arm,), "curves", **kw)

    calls: list[str] = []
    execute = _fake_execute(calls)

    def run(exp: Experiment, root: str) -> None:
        run_experiment(exp, _specs(exp), tmp_path / exp.name / root, LocalBackend(0), "quick",
                       execute, False, experiments_dir=tmp_path)  # fmt: skip

    run(experiment("first"), "quick")
    run(experiment("timed", serial=True), "quick")  # its timings are its own: trained
    run(experiment("plain"), "quick")  # a copy of first's
    assert calls == ["a__s0", "a__s0"]
    source = tmp_path / "first" / "quick" / "a__s0"
    (source / "evaluation-final-moved0.5").mkdir()  # a transfer of first's experiment
    shutil.rmtree(tmp_path / "timed")
    shutil.rmtree(tmp_path / "plain")
    calls.clear()
    run(experiment("plain"), "quick")  # would bring first's foreign evaluation: trained
    assert calls == ["a__s0"]
    # an experiment whose arm flies transfers needs them in its own run: trained
    calls.clear()
    moved = experiment("aged", transfers=lambda p, label: (("moved1", ()),),
                       transfer_labels=("a",))  # fmt: skip
    run(moved, "quick")
    assert calls == ["a__s0"]


def test_a_transfer_that_cannot_resolve_is_refused_before_any_training(tmp_path):
    from sagin.config import ConfigError

    arm = Arm("a", "mappo-rbhr-ckm", "probe")
    exp = Experiment("aged", "Fig. x", "aged", lambda profile: (arm,), "curves",
                     transfers=lambda p, label: (("perfect", ("ckm.perfect=true",)),),
                     transfer_labels=("a",))  # fmt: skip
    # an experiment-wide --set the transfer's map without error refuses
    specs = exp.runs("quick", 1, extra_overrides=(*TINY, "ckm.refresh.samples_per_slot=2"))
    calls: list[str] = []
    with pytest.raises(ConfigError, match=r"a__s0's evaluation evaluation-perfect .*ckm\.perfect"):
        run_experiment(exp, specs, tmp_path, LocalBackend(0), "quick", _fake_execute(calls), False)
    assert calls == [] and not (tmp_path / "a__s0").exists()
    # without it the same experiment runs
    run_experiment(exp, _specs(exp), tmp_path, LocalBackend(0), "quick", _fake_execute(calls),
                   False)  # fmt: skip
    assert calls == ["a__s0"]


def _fake_execute_with_config(calls: list[str]):
    """A fake runner that, as the real one, writes the configuration the spec resolves to."""
    plain = _fake_execute(calls)

    def execute(spec: RunSpec, root: str, cwd: str | None = None) -> RunResult:
        run = Path(root) / spec.run_name
        run.mkdir(parents=True, exist_ok=True)
        (run / "config.yaml").write_text(yaml.safe_dump(resolved_config(spec)))
        return plain(spec, root, cwd)

    return execute


def test_a_run_is_reused_under_another_label_and_spelling_of_its_configuration(tmp_path):
    """``sweep-channel``'s ``L10:K10:D4`` point and ``ablation --set num_paths=10`` train
    the same model: the label and the overrides' spelling are not part of the run."""
    point = ("scenario.channel.num_paths=4", "scenario.channel.rician_k_db=10")
    first = _experiment(Arm("a:L4:K10", "mappo-rbhr-csi", "learned", point))
    second = Experiment("other", "Fig. o", "other", lambda profile: (
        Arm("a", "mappo-rbhr-csi", "learned"), Arm("b", "mappo-rb-csi", "learned")),
        "curves")  # fmt: skip
    calls: list[str] = []
    execute = _fake_execute_with_config(calls)
    run_experiment(
        first, _specs(first), tmp_path / "tiny" / "quick", LocalBackend(0), "quick", execute,
        False, experiments_dir=tmp_path,
    )  # fmt: skip
    extra = ("scenario.channel.num_paths=4",)
    specs = [
        s._replace(overrides=(*s.overrides, *extra))
        for s in second.runs("quick", 1, extra_overrides=TINY, train_args=TRAIN_ARGS)
    ]
    specs = [s._replace(eval_episodes=2) for s in specs]
    root = tmp_path / "other" / "quick-L4"
    calls.clear()
    run_experiment(second, specs, root, LocalBackend(0), "quick", execute, False,
                   experiments_dir=tmp_path)  # fmt: skip
    assert calls == ["b__s0"]  # "a" is the copy of "tiny"'s "a:L4:K10"
    done = json.loads((root / "a__s0" / "done.json").read_text())
    assert done["spec"]["label"] == "a" and done["reused_from"].endswith("a-L4-K10__s0")
    # Another resolved value is another run: trained, not copied.
    calls.clear()
    other_root = tmp_path / "other" / "quick-L5"
    five = [s._replace(overrides=(*s.overrides[:-1], "scenario.channel.num_paths=5"))
            for s in specs]  # fmt: skip
    run_experiment(second, five, other_root, LocalBackend(0), "quick", execute, False,
                   experiments_dir=tmp_path)  # fmt: skip
    assert sorted(calls) == ["a__s0", "b__s0"]
    # Without its config.yaml a run spelled otherwise cannot show it is the same one.
    (tmp_path / "tiny" / "quick" / "a-L4-K10__s0" / "config.yaml").unlink()
    shutil.rmtree(root)
    calls.clear()
    third = tmp_path / "other" / "quick-L4b"
    run_experiment(second, specs, third, LocalBackend(0), "quick", execute, False,
                   experiments_dir=tmp_path)  # fmt: skip
    assert sorted(calls) == ["a__s0", "b__s0"]


def _as_if_run_under_older_defaults(run: Path, key: str, value) -> None:
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    section, name = key.split(".")
    cfg[section][name] = value
    (run / "config.yaml").write_text(yaml.safe_dump(cfg))


def test_a_run_under_a_profiles_earlier_defaults_is_neither_skipped_nor_reused(tmp_path):
    """Same spec (profile and overrides), other resolved values: the profile changed since."""
    exp = _experiment(Arm("a", "mappo-rbhr-csi", "learned"), Arm("ao", "ao-joint-csi", "ao"))
    specs = _specs(exp, seeds=2)
    calls: list[str] = []
    execute = _fake_execute_with_config(calls)
    root = tmp_path / "tiny" / "quick"
    run_experiment(exp, specs, root, LocalBackend(0), "quick", execute, False)
    assert all(config_drift(s, root / s.run_name) == [] for s in specs)
    # A baseline does not read train.*, and ao.seed is the run's own seed: no drift.
    _as_if_run_under_older_defaults(root / "ao__s1", "train.episodes", 600)
    assert yaml.safe_load((root / "ao__s1" / "config.yaml").read_text())["ao"]["seed"] == 1
    by_name = {s.run_name: s for s in specs}
    assert config_drift(by_name["ao__s1"], root / "ao__s1") == []
    # ... but a folder whose AO run has another seed's ao.seed holds another seed's run.
    _as_if_run_under_older_defaults(root / "ao__s1", "ao.seed", 0)
    assert config_drift(by_name["ao__s1"], root / "ao__s1") == [
        "ao.seed: 0 (now 1, the run's seed)"
    ]
    _as_if_run_under_older_defaults(root / "ao__s1", "ao.seed", 1)
    calls.clear()
    run_experiment(exp, specs, root, LocalBackend(0), "quick", execute, False)
    assert calls == []
    # A learned run trained with another budget than the profile gives now is refused.
    _as_if_run_under_older_defaults(root / "a__s1", "train.episodes", 600)
    assert config_drift(by_name["a__s1"], root / "a__s1") == ["train.episodes: 600 (now 2)"]
    # only MADDPG reads maddpg.*
    _as_if_run_under_older_defaults(root / "a__s0", "maddpg.rank_feature", True)
    assert config_drift(by_name["a__s0"], root / "a__s0") == []
    maddpg = by_name["a__s0"]._replace(variant="maddpg-csi")
    assert config_drift(maddpg, root / "a__s0") == ["maddpg.rank_feature: True (now False)"]
    # a probe counts the training's acquisitions: train.* matters to it too
    probe = by_name["a__s1"]._replace(kind="probe")
    assert config_drift(probe, root / "a__s1") == ["train.episodes: 600 (now 2)"]
    # train.py's --episodes among a spec's arguments is part of what it resolves to
    for args in (
        ("--episodes", "600"),
        ("--episodes=600",),
        ("--episodes", "5", "--episodes", "600"),
    ):
        longer = by_name["a__s1"]._replace(train_args=(*TRAIN_ARGS, *args))
        assert config_drift(longer, root / "a__s1") == []
    with pytest.raises(MixedRunError, match=r"another configuration .*train.episodes: 600"):
        run_experiment(exp, specs, root, LocalBackend(0), "quick", execute, False)
    # ... and another experiment does not copy it as if it were the same run.
    other = Experiment("other", *[getattr(exp, f) for f in ("paper_ref", "title", "arms",
                                                             "output")])  # fmt: skip
    run_experiment(
        other, _specs(other, seeds=2), tmp_path / "other" / "quick", LocalBackend(0), "quick",
        execute, False, experiments_dir=tmp_path,
    )  # fmt: skip
    assert calls == ["a__s1"]  # run again; a__s0 and both AO runs are copies
    assert (tmp_path / "other" / "quick" / "a__s0" / "done.json").is_file()


def test_execute_run_redoes_an_unfinished_folder(tmp_path):
    (spec,) = _specs(_experiment(Arm("p", "mappo-rbhr-csi", "probe")))
    run = tmp_path / spec.run_name
    run.mkdir()
    (run / "stale.txt").write_text("from an interrupted attempt")
    res = execute_run(spec, tmp_path)
    assert res.ok, res.error
    assert is_finished(run) and not (run / "stale.txt").exists()
    counters = json.loads((run / "counters.json").read_text())
    assert counters["acquisitions_per_mission"] == 2 * (40 + 1)  # U (N + 1), perfect CSI
    bad = spec._replace(variant="no-such-variant", label="bad")
    res = execute_run(bad, tmp_path)
    assert not res.ok and "no-such-variant" in res.error and not is_finished(tmp_path / "bad__s0")


# ---------------------------------------------------------------------------- end to end


@pytest.fixture
def fake_ao(monkeypatch):
    """A stand-in for :func:`sagin.baselines.ao.run.run_ao` (what the AO method calls) writing
    its run folder with known SEE values, so the aggregation test is fast and checks exact
    numbers (the real one: test_ao.py)."""
    from sagin.baselines.ao import run as ao_run

    def run_ao(cfg, variant, out, *, episodes, eval_seed, **_):
        (out / "evaluation").mkdir(parents=True)
        (out / "config.yaml").write_text(yaml.safe_dump(to_dict(cfg)))
        (out / "run.json").write_text(json.dumps({"algo": variant}))
        seed = cfg.ao.seed
        with open(out / "evaluation" / "evaluation.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["policy", "seed", "see_bpj", "secrecy_bits", "energy_j", "arrival_error_m"])
            for k in range(episodes):
                w.writerow([variant, eval_seed + k, 90_000.0 + 100 * k + seed, 1.0, 1.0, 0.0])
        counters = {"acquisitions_per_mission": 1234.0, "multiplications_per_slot": 5.0e6,
                    "inference_s_per_slot": 0.01, "iterations": 3, "restarts": 2}  # fmt: skip
        (out / "counters.json").write_text(json.dumps(counters))
        return None, counters

    monkeypatch.setattr(ao_run, "run_ao", run_ao)
    return run_ao


@pytest.mark.slow
def test_curves_and_tables_in_process(tmp_path, fake_ao):
    exp = _experiment(
        Arm("mappo-rbhr-csi", "mappo-rbhr-csi", "learned"),
        Arm("ao-joint-csi", "ao-joint-csi", "ao"),
        reference="mappo-rbhr-csi",
    )
    specs = _specs(exp, seeds=2)
    report = run_experiment(exp, specs, tmp_path, LocalBackend(0), "quick", progress=False)
    assert not report.failed, report.failed
    out = tmp_path / "results"
    assert _png(out / "tiny_curves.png") and _png(out / "tiny_final.png")
    summary = list(csv.DictReader(open(out / "summary.csv")))
    assert [r["label"] for r in summary] == ["mappo-rbhr-csi", "ao-joint-csi"]
    ao = summary[1]
    # per-seed means 90 050 and 90 051 (2 missions each): their mean and t-CI over 2 seeds
    assert float(ao["see_mean_bpj"]) == pytest.approx(90_050.5)
    assert float(ao["see_ci95_bpj"]) == pytest.approx(stats.t.ppf(0.975, 1) * 0.5)
    assert "| AO-Joint-CSI | `ao-joint-csi` | ao | 2 |" in (out / "summary.md").read_text()
    # robust statistics: the fake AO's per-mission SEE is 90 000 + 100 k + seed
    robust = {r["label"]: r for r in csv.DictReader(open(out / "robust.csv"))}
    assert float(robust["ao-joint-csi"]["mean_bpj"]) == pytest.approx(90_050.5)
    assert robust["ao-joint-csi"]["poi_vs"] == "mappo-rbhr-csi"
    assert 0.0 <= float(robust["ao-joint-csi"]["poi"]) <= 1.0
    raw = json.loads((out / "marl_eval.json").read_text())
    runs = raw["sagin"]["tiny-quick"]["ao-joint-csi"]
    assert sorted(runs) == ["run_0", "run_1"]
    assert runs["run_1"]["absolute_metrics"]["see_bpj"] == [90_001.0, 90_101.0]
    learned = raw["sagin"]["tiny-quick"]["mappo-rbhr-csi"]["run_0"]
    assert any(k.startswith("step_") for k in learned) and "absolute_metrics" in learned
    curves = list(csv.DictReader(open(out / "curves.csv")))
    eval_rows = [r for r in curves if r["metric"] == "eval_see_bpj"]
    # The evaluation due after mission 1 comes before the first update: skipped (the untrained
    # policy is no candidate); the one after mission 2 runs.
    assert [int(r["episode"]) for r in eval_rows] == [2]
    assert all(r["seeds"] == "2" for r in eval_rows)
    run = tmp_path / "mappo-rbhr-csi__s0"
    rows = list(csv.DictReader(open(run / "training.csv")))
    assert [r["episode"] for r in rows] == ["1", "2"] and float(rows[1]["value_loss"]) > 0
    assert len(list(csv.DictReader(open(run / "evaluation" / "evaluation.csv")))) == 2
    # The final model flies the same missions as the selected one, and both are reported.
    final = list(csv.DictReader(open(run / "evaluation-final" / "evaluation.csv")))
    assert [r["seed"] for r in final] == ["20000", "20001"]
    assert "final model SEE" in (out / "summary.md").read_text()
    assert "development, seeds 20000-20001" in (out / "summary.md").read_text()
    per_seed = [
        read_evaluation(tmp_path / f"mappo-rbhr-csi__s{s}" / "evaluation-final" / "evaluation.csv")
        for s in (0, 1)
    ]
    assert float(summary[0]["see_final_mean_bpj"]) == pytest.approx(
        np.mean([x.mean() for x in per_seed])
    )
    assert summary[1]["see_final_mean_bpj"] == "nan"  # AO has no final model
    robust_final = {r["label"]: r for r in csv.DictReader(open(out / "robust-final.csv"))}
    assert robust_final["ao-joint-csi"]["mean_bpj"] == robust["ao-joint-csi"]["mean_bpj"]
    assert float(robust_final["mappo-rbhr-csi"]["mean_bpj"]) == pytest.approx(
        np.mean(np.concatenate(per_seed))
    )

    # The sealed test block only when asked for, by name.
    sealed = exp.runs("quick", 1, ("ao-joint-csi",), TINY, missions="test")
    report = run_experiment(exp, sealed, tmp_path / "sealed", LocalBackend(0), "quick",
                            progress=False)  # fmt: skip
    assert not report.failed, report.failed
    ev = tmp_path / "sealed" / "ao-joint-csi__s0" / "evaluation" / "evaluation.csv"
    assert next(r["seed"] for r in csv.DictReader(open(ev))) == str(TEST_SEED)
    assert (
        "the sealed test block, seeds 50000-"
        in (tmp_path / "sealed" / "results" / "summary.md").read_text()
    )
    with pytest.raises(ValueError, match="--missions: 'holdout'"):
        exp.runs("quick", 1, missions="holdout")

    # The two tables from the same kinds of runs.
    for output, needle in (("complexity", "5.00e+06"), ("overhead", "1.23e+03")):
        tab = _experiment(
            Arm("mappo-rbhr-csi", "mappo-rbhr-csi", "learned" if output == "complexity" else
                "probe"),
            Arm("ao-joint-csi", "ao-joint-csi", "ao"),
            output=output, one_seed=True,
        )  # fmt: skip
        root = tmp_path / output
        report = run_experiment(tab, _specs(tab), root, LocalBackend(0), "quick", progress=False)
        assert not report.failed, report.failed
        md = (root / "results" / f"{output}.md").read_text()
        assert needle in md and "n/a" not in md, md
    md = (tmp_path / "overhead" / "results" / "overhead.md").read_text()
    assert "| 8.20e+01 | 2 | 1.64e+02 |" in md  # U (N + 1) = 82 per mission x 2 missions
    comp = list(csv.DictReader(open(tmp_path / "complexity" / "results" / "complexity.csv")))
    assert float(comp[0]["multiplications_per_slot"]) > 2 * 128 * 128  # two hidden layers


def test_ao_budget_curve_reports_each_budgets_time(tmp_path, fake_ao):
    exp = EXPERIMENTS["ao-budget"]
    labels = [a.label for a in exp.all_arms("swarm20")]
    assert labels[:2] == ["ao-joint-csi:R1xI1", "ao-joint-csi:R2xI3"] and len(labels) == 18
    assert labels[-1] == "ao-fpa-csi:R120xI10"
    assert exp.reference == "ao-joint-csi:R2xI3"  # the default budget (config.ao)
    specs = exp.runs("quick", 1, ("ao-joint-csi:R1xI1", "ao-fpa-csi:R8xI10"), TINY)
    assert specs[1].overrides[-2:] == ("ao.restarts=8", "ao.iterations=10")
    report = run_experiment(exp, specs, tmp_path, LocalBackend(0), "quick", progress=False)
    assert not report.failed, report.failed
    rows = {r["label"]: r for r in csv.DictReader(open(tmp_path / "results" / "budget.csv"))}
    assert rows["ao-fpa-csi:R8xI10"]["restarts"] == "8"
    assert rows["ao-fpa-csi:R8xI10"]["iterations"] == "10"
    assert float(rows["ao-joint-csi:R1xI1"]["inference_ms_per_slot"]) == pytest.approx(10.0)
    md = (tmp_path / "results" / "budget.md").read_text()
    assert "| AO-FPA-CSI | slot | 8 | 10 | 1 |" in md
    assert _png(tmp_path / "results" / "budget.png")


@pytest.mark.slow
def test_local_processes_end_to_end(tmp_path):
    exp = _experiment(
        Arm("mappo-rbhr-csi", "mappo-rbhr-csi", "learned"),
        Arm("probe", "mappo-rbhr-csi", "probe"),
    )
    report = run_experiment(exp, _specs(exp), tmp_path, LocalBackend(2), "quick", progress=False)
    assert not report.failed, report.failed
    assert all(is_finished(tmp_path / s.run_name) for s in report.planned)
    log = (tmp_path / "mappo-rbhr-csi__s0" / "log.txt").read_text()
    assert "train.py" in log and "sagin.evaluate" in log


@pytest.mark.slow
def test_ray_backend_on_a_local_instance(tmp_path):
    pytest.importorskip("ray", reason="the Ray backend is optional: pip install 'sagin[ray]'")
    from sagin.experiments import RayBackend

    exp = _experiment(Arm("probe", "mappo-rbhr-csi", "probe"), output="overhead", one_seed=True)
    report = run_experiment(
        exp, _specs(exp), tmp_path, RayBackend(num_cpus=1), "quick", progress=False
    )
    assert not report.failed, report.failed
    assert is_finished(tmp_path / "probe__s0")
    assert "8.20e+01" in (tmp_path / "results" / "overhead.md").read_text()


def test_ray_backend_refuses_a_negative_retry_count():
    from sagin.experiments import RayBackend

    with pytest.raises(ValueError, match="max_retries must be >= 0"):
        RayBackend(max_retries=-1)


def test_cli_lists_and_dry_runs(tmp_path, capsys):
    assert cli(["list"]) == 0
    assert "Fig. fig4" in capsys.readouterr().out
    assert cli(["ablation", "--dry-run", "--seeds", "1", "--root", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "mappo-rbhr-csi-nolink__s0" in out and "to run" in out
    # six learned CSI arms (RELATIVE_COST, measured on swarm20): RBHR 1.5, HR 1.7, RB 1.5,
    # NoTra 2.5, NoMA 2.1, NoLink 1.2
    assert "to run: about 10.5 MAPPO runs" in out
    assert cli(["compare", "--only", "nope", "--root", str(tmp_path)]) == 2


def test_derived_profile_runs_the_same_runs_as_its_base_with_set(tmp_path, capsys, monkeypatch):
    from sagin.experiments.__main__ import parse_args

    args = parse_args(["ablation", "--profile", "swarm20-L10", "--set", "train.gamma=0.9"])
    assert args.profile == "swarm20" and args.root_name == "swarm20-L10"
    assert args.overrides == ["scenario.channel.num_paths=10", "train.gamma=0.9"]
    same = parse_args(["ablation", "--profile", "swarm20", "--set",
                       "scenario.channel.num_paths=10", "--set", "train.gamma=0.9"])  # fmt: skip
    exp = EXPERIMENTS["ablation"]
    assert exp.runs(args.profile, 2, (), tuple(args.overrides)) == exp.runs(
        same.profile, 2, (), tuple(same.overrides)
    )
    # its own default folder, never the base profile's
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    assert cli(["ablation", "--profile", "swarm20-L10", "--seeds", "1", "--dry-run"]) == 0
    assert "folder logs/experiments/ablation/swarm20-L10\n" in capsys.readouterr().out


@pytest.mark.slow
def test_cost_estimate_from_a_measured_fraction(tmp_path):
    from sagin.experiments.estimate import run_estimate

    exp = _experiment(Arm("mappo-rbhr-csi", "mappo-rbhr-csi", "learned"))
    path = run_estimate(exp, "quick", 3, 2, tmp_path, LocalBackend(0), 3, progress=False)
    md = path.read_text()
    # one row per arm: the quick profile's 3000 missions, projected from 3
    assert "| mappo-rbhr-csi | 3000 |" in md and "core-hours" in md, md
    done = json.loads((tmp_path / "mappo-rbhr-csi__s0" / "done.json").read_text())
    assert "train.episodes=3" in done["spec"]["overrides"]


def test_export_keeps_the_small_artifacts_and_refuses_a_different_run(tmp_path):
    from sagin.experiments.records import MAX_MODEL_BYTES, export_runs

    exp = _experiment(Arm("a", "mappo-rbhr-csi", "learned"))
    (spec,) = _specs(exp)
    run = tmp_path / "root" / spec.run_name
    (run / "evaluation").mkdir(parents=True)
    (run / "tb").mkdir()
    (run / "tb" / "events.out").write_text("x")
    (run / "checkpoints").mkdir()
    (run / "checkpoints" / "latest.zip").write_bytes(b"z")
    (run / "evaluation" / "evaluation.csv").write_text("policy,seed\n")
    (run / "config.yaml").write_text("a: 1\n")
    (run / "best_model.zip").write_bytes(b"0" * (MAX_MODEL_BYTES + 1))
    dest = tmp_path / "results"
    assert export_runs(tmp_path / "root", dest, [spec]) == []  # not finished: nothing
    write_json_atomic(run / "done.json", {"spec": spec._asdict()})
    (out,) = export_runs(tmp_path / "root", dest, [spec])
    kept = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert kept == ["config.yaml", "done.json", "evaluation/evaluation.csv"]
    other = spec._replace(overrides=("train.gamma=0.5",))
    write_json_atomic(run / "done.json", {"spec": other._asdict()})
    with pytest.raises(ValueError, match="different run"):
        export_runs(tmp_path / "root", dest, [other])
    # The same spec under changed profile defaults is another run: not overwritten either.
    write_json_atomic(run / "done.json", {"spec": spec._asdict()})
    (run / "config.yaml").write_text("a: 2\n")
    with pytest.raises(ValueError, match="another resolved configuration"):
        export_runs(tmp_path / "root", dest, [spec])
    assert (out / "config.yaml").read_text() == "a: 1\n"


def test_a_seed_of_another_configuration_is_not_exported_beside_the_others(tmp_path, capsys):
    from sagin.experiments.aggregate import aggregate
    from sagin.experiments.records import export_runs

    exp = _experiment(Arm("a", "mappo-rbhr-csi", "learned"))
    specs = _specs(exp, seeds=2)
    root, dest = tmp_path / "root", tmp_path / "results"
    for spec in specs:
        run = root / spec.run_name
        (run / "evaluation").mkdir(parents=True)
        (run / "evaluation" / "evaluation.csv").write_text("policy,seed,see_bpj\na,1,1.0\n")
        (run / "config.yaml").write_text(yaml.safe_dump(resolved_config(spec)))
        write_json_atomic(run / "done.json", {"spec": spec._asdict(), "wall_s": 1.0})
    export_runs(root, dest, specs[:1])
    # seed 1 trained after the profile's budget changed
    _as_if_run_under_older_defaults(root / specs[1].run_name, "train.episodes", 3000)
    with pytest.raises(ValueError, match=r"seed 1 of 'a' ran with train.episodes = 3000"):
        export_runs(root, dest, specs[1:])
    assert not (dest / specs[1].run_name).exists()
    # Copied in by hand instead: the aggregation says so, in its table too.
    shutil.copytree(root / specs[1].run_name, dest / specs[1].run_name)
    aggregate(exp, dest, specs, "quick")
    assert "seeds of 'a' ran under different configurations" in capsys.readouterr().err
    md = (dest / "results" / "summary.md").read_text()
    assert "train.episodes: 2 in seed 0, 3000 in seed 1" in md


def test_a_bound_run_reads_like_any_baseline(tmp_path):
    (spec,) = _specs(_experiment(Arm("bound-greedy-ckm", "greedy-ckm", "bound")))
    spec = spec._replace(
        overrides=(*spec.overrides, "ckm.spacing_m=50.0", "ckm.map_spacing_m=10.0",
                   f"ckm.cache_dir={tmp_path / 'ckm'}")
    )  # fmt: skip
    res = execute_run(spec, tmp_path)
    assert res.ok, res.error
    run = tmp_path / spec.run_name
    for name in ("config.yaml", "run.json", "evaluation/bound.json", "evaluation/evaluation.csv"):
        assert (run / name).is_file(), name
    bound = json.loads((run / "evaluation" / "bound.json").read_text())
    see = read_evaluation(run / "evaluation" / "evaluation.csv")
    np.testing.assert_allclose(see, bound["achieved_see_bpj"])
    # The exhaustive optimum at 2 UAVs: at least what Greedy-CKM itself gets on its paths.
    assert bound["method"] == "exhaustive"
    # (its fading is its own draw, with N_ff = 2 here: compared on the mean, with room)
    assert np.mean(bound["bound_see_bpj"]) >= 0.8 * np.mean(bound["policy_see_bpj"])


def test_zero_seeds_and_a_truncated_done_json_are_refused_by_name(tmp_path, capsys):
    from sagin.experiments.__main__ import main as experiments_main

    assert experiments_main(["compare", "--seeds", "0", "--root", str(tmp_path / "x")]) == 2
    assert "--seeds" in capsys.readouterr().err and not (tmp_path / "x").exists()
    run = tmp_path / "root" / "greedy-ckm__s0"
    run.mkdir(parents=True)
    (run / "done.json").write_text('{"spec": {')
    argv = ["compare", "--profile", "quick", "--seeds", "1", "--only", "greedy-ckm",
            "--root", str(tmp_path / "root"), "--aggregate-only", "--no-progress"]  # fmt: skip
    assert experiments_main(argv) == 2
    err = capsys.readouterr().err
    assert "done.json: not a readable done.json" in err and str(run) in err


def test_a_folder_owned_by_a_live_process_is_never_touched(tmp_path):
    from sagin.experiments.runner import held_lock

    exp = _experiment(Arm("p", "mappo-rbhr-csi", "probe"))
    (spec,) = _specs(exp)
    root = tmp_path / "root"
    run = root / spec.run_name
    run.mkdir(parents=True)
    (run / "partial.txt").write_text("a worker is writing here")
    # A live worker (e.g. of a killed driver) holds the run: the new attempt leaves it alone.
    with held_lock(root / ".staging" / f"{spec.run_name}.lock", "run"):
        res = execute_run(spec, root)
    assert not res.ok and "held by a live process" in res.error
    assert (run / "partial.txt").read_text() == "a worker is writing here"
    # A live driver holds the folder: a second driver is refused before doing anything.
    with held_lock(root / ".driver.lock", "experiment folder"):
        with pytest.raises(ValueError, match="one driver per folder"):
            run_experiment(exp, [spec], root, LocalBackend(0), "quick", progress=False)
    # Once released (its owner died or finished), the run is redone.
    res = execute_run(spec, root)
    assert res.ok, res.error
    assert not (run / "partial.txt").exists()


def test_runs_eta_from_the_finished_runs():
    from sagin.experiments.driver import RunsETA

    eta = RunsETA({"a": 1.0, "b": 1.0, "c": 0.5, "d": 7.0}, parallel=2)
    # 100 s per unit: 8.5 units left over 2 workers
    assert eta.finished("a", 100.0) == "1/4 runs, about 7 min left"
    assert eta.finished("d", 700.0) == "2/4 runs, about 1 min left"  # 1.5 units over 2
    assert eta.finished("b", 100.0) == "3/4 runs, about 1 min left"  # 0.5 units, one run
    assert eta.finished("c", 50.0) == "4/4 runs"
    assert RunsETA({"x": 1.0, "y": 60.0}, 1).finished("x", 120.0) == "1/2 runs, about 2.0 h left"


def test_expected_cost_takes_a_profiles_own_measurement_first():
    from sagin.experiments.registry import expected_cost

    def cost(label, profile):
        (spec,) = [s for s in EXPERIMENTS["compare"].runs(profile, seeds=1) if s.label == label]
        return expected_cost(spec)

    assert cost("maddpg-csi-per-slot", "quick") == 7.0  # RELATIVE_COST, measured on quick
    assert cost("maddpg-csi-per-slot", "swarm20") == 36.0  # swarm20's own
    assert cost("maddpg-csi-per-episode", "swarm20") == 1.8
    # A kind of swarm20's own (AO plans 10 missions, no training) before the quick one's.
    assert cost("ao-joint-csi", "swarm20") == 0.08 and cost("ao-joint-csi", "quick") == 0.5
    assert cost("greedy-ckm", "swarm20") == 0.01 and cost("mappo-rbhr-ckm", "paper") == 1.0
    # An AO budget costs in proportion to its restarts (and a little more with 10 iterations).
    budget = {s.label: expected_cost(s) for s in EXPERIMENTS["ao-budget"].runs("swarm20", 1)}
    assert budget["ao-joint-csi:R2xI3"] == pytest.approx(0.08)
    assert budget["ao-joint-csi:R8xI10"] == pytest.approx(0.08 * 4 * 1.26)


def test_projected_wall_time_schedules_the_longest_runs_first():
    from sagin.experiments.registry import projected_wall_s

    assert projected_wall_s([1.0, 1.0, 1.0, 1.0], 2, 100.0) == 200.0
    assert projected_wall_s([7.0, 1.0, 1.0], 2, 10.0) == 70.0  # the longest run bounds it
    assert projected_wall_s([3.0, 2.0, 2.0, 1.0], 2, 1.0) == 4.0  # 3+1 | 2+2
    assert projected_wall_s([1.0, 1.0], 64, 5.0) == 5.0 and projected_wall_s([], 4, 5.0) == 0.0
    with pytest.raises(ValueError, match="cores"):
        projected_wall_s([1.0], 0, 1.0)


def test_training_csv_keeps_the_rows_of_a_run_resumed_on_another_machine(tmp_path):
    """A run committed mid-way with its training.csv (not its events) and resumed elsewhere:
    the new events add their missions, the committed rows stay, the events win on overlap."""
    from torch.utils.tensorboard import SummaryWriter

    from sagin.experiments.runfiles import read_training, write_training_csv

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("scenario:\n  mission: {num_slots: 4}\n  uav: {count: 5}\n")
    per_mission = 20
    writer = SummaryWriter(str(run / "tb" / "first"))
    for ep in (1, 2, 3):
        writer.add_scalar("swarm/see_bpj", 100.0 + ep, ep * per_mission)
    writer.close()
    first = read_training(write_training_csv(run))
    np.testing.assert_array_equal(first["train_see_bpj"], [101.0, 102.0, 103.0])
    # The other machine: the committed training.csv, the events of the continuation only.
    shutil.rmtree(run / "tb")
    writer = SummaryWriter(str(run / "tb" / "second"))
    for ep in (3, 4, 5):
        writer.add_scalar("swarm/see_bpj", 200.0 + ep, ep * per_mission)
        writer.add_scalar("train/value_loss", 0.5, ep * per_mission)
    writer.close()
    merged = read_training(write_training_csv(run))
    np.testing.assert_array_equal(merged["episode"], [1, 2, 3, 4, 5])
    np.testing.assert_array_equal(merged["train_see_bpj"], [101.0, 102.0, 203.0, 204.0, 205.0])
    assert np.isnan(merged["value_loss"][0]) and merged["value_loss"][4] == 0.5


def test_a_terminated_driver_ends_its_workers(tmp_path):
    """SIGTERM to a driver (kill, a scheduler's stop) ends its running workers as Ctrl-C does:
    no run keeps training unowned after its driver is gone."""
    import os
    import signal
    import subprocess
    import time

    (tmp_path / "slowexec.py").write_text(
        "import os, time\n"
        "def execute(spec, root, cwd):\n"
        "    open(os.path.join(root, 'worker.pid'), 'w').write(str(os.getpid()))\n"
        "    time.sleep(120)\n"
    )
    code = (
        f"import sys; sys.path.insert(0, {str(tmp_path)!r})\n"
        "from pathlib import Path\n"
        "from sagin.experiments.backends import LocalBackend\n"
        "from slowexec import execute\n"
        f"LocalBackend(1).run(['run'], Path({str(tmp_path)!r}), lambda r: None, execute)\n"
    )
    driver = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)
    pid_file = tmp_path / "worker.pid"
    deadline = time.monotonic() + 60
    while not (pid_file.is_file() and pid_file.read_text()) and time.monotonic() < deadline:
        time.sleep(0.1)
    worker = int(pid_file.read_text())
    driver.send_signal(signal.SIGTERM)
    driver.wait(timeout=30)
    assert driver.returncode != 0

    def alive(pid: int) -> bool:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().split()[2]
        except FileNotFoundError:
            return False
        return state != "Z"

    deadline = time.monotonic() + 20
    while alive(worker) and time.monotonic() < deadline:
        time.sleep(0.1)
    if alive(worker):
        os.kill(worker, signal.SIGKILL)
        pytest.fail("the worker outlived its terminated driver")


def test_a_terminated_experiment_command_says_so_in_one_line(tmp_path):
    """SIGTERM (or Ctrl-C) to ``python -m sagin.experiments``: exit 130 with one line that says
    what is kept and how to continue, no traceback."""
    import signal
    import subprocess
    import time

    root = tmp_path / "exp"
    cmd = [sys.executable, "-m", "sagin.experiments", "compare", "--profile", "quick",
           "--only", "mappo-rbhr-csi", "--seeds", "1", "--workers", "1", "--no-progress",
           "--root", str(root), *[a for kv in TINY for a in ("--set", kv)],
           "--set", "train.episodes=50"]  # fmt: skip
    driver = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True)  # fmt: skip
    staged = root / ".staging" / "mappo-rbhr-csi__s0"
    deadline = time.monotonic() + 120
    while not staged.is_dir() and driver.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert driver.poll() is None, driver.communicate()
    driver.send_signal(signal.SIGTERM)
    _, err = driver.communicate(timeout=60)
    assert driver.returncode == 130, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert err.startswith("interrupted:") and str(root) in err


_KILLABLE = """
import json, sys
from sagin.experiments.registry import RunSpec
from sagin.experiments.runner import execute_run
spec = {k: tuple(v) if isinstance(v, list) else v for k, v in json.loads(sys.argv[1]).items()}
execute_run(RunSpec(**spec), sys.argv[2])
"""


@pytest.mark.slow
@pytest.mark.parametrize(
    "variant, extra",
    [
        ("mappo-rbhr-csi", ()),
        ("maddpg-csi", ("maddpg.batch_size=16", "maddpg.learning_starts=40")),
    ],
)
def test_an_experiment_run_killed_mid_training_is_continued_bit_identically(
    tmp_path, variant, extra
):
    """A driver killed (SIGKILL) during a learned run's training: the next attempt continues
    the staged training with ``train.py --resume`` and ends with the models and evaluation of
    an uninterrupted run; a staged training of another configuration is redone instead."""
    import signal
    import subprocess
    import sys
    import time
    import zipfile

    import torch

    from policies import MADDPG, MAPPO
    from sagin.experiments.runner import resumable_training

    (spec,) = _specs(_experiment(Arm("a", variant, "learned")), eval_episodes=1)
    spec = spec._replace(overrides=(*spec.overrides, "train.episodes=3", *extra))
    whole, part = tmp_path / "whole", tmp_path / "part"
    assert execute_run(spec, whole).ok

    steps_per_mission = 2 * 40  # U N agent-steps
    victim = subprocess.Popen(
        [sys.executable, "-c", _KILLABLE, json.dumps(spec._asdict()), str(part)],
        cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    staging = part / ".staging" / spec.run_name
    deadline, seen = time.monotonic() + 300, False
    while time.monotonic() < deadline and victim.poll() is None and not seen:
        for latest in staging.glob("*/checkpoints/latest.zip"):
            try:
                with zipfile.ZipFile(latest) as zf:
                    seen = json.loads(zf.read("data"))["num_timesteps"] == steps_per_mission
            except (OSError, ValueError, KeyError, zipfile.BadZipFile):
                pass  # being replaced
        time.sleep(0.01)
    victim.send_signal(signal.SIGKILL)
    victim.wait()
    assert seen, "the run ended before its first checkpoint was seen"
    assert not (part / spec.run_name).exists()
    # Another configuration under the same name is not continued.
    assert resumable_training(spec._replace(overrides=(*spec.overrides, "train.gamma=0.9")),
                              staging) is None  # fmt: skip
    trained = resumable_training(spec, staging)
    assert trained is not None

    res = execute_run(spec, part)
    assert res.ok, res.error
    a_run, b_run = whole / spec.run_name, part / spec.run_name
    done = json.loads((b_run / "done.json").read_text())
    assert (
        done["resumed"] is True
        and json.loads((a_run / "done.json").read_text())["resumed"] is False
    )
    assert "continuing the interrupted training" in (b_run / "log.txt").read_text()
    assert len(json.loads((b_run / "run.json").read_text())["resumes"]) == 1
    cls = MADDPG if variant.startswith("maddpg") else MAPPO
    for name in ("final_model.zip", "best_model.zip"):
        a = cls.load(a_run / name, device="cpu").policy.state_dict()
        b = cls.load(b_run / name, device="cpu").policy.state_dict()
        for key in a:
            assert torch.equal(a[key], b[key]), (name, key)
    np.testing.assert_array_equal(
        read_evaluation(a_run / "evaluation" / "evaluation.csv"),
        read_evaluation(b_run / "evaluation" / "evaluation.csv"),
    )
    assert (a_run / "training.csv").read_text() == (b_run / "training.csv").read_text()
    # Only what a continuation reads is dropped: no replay buffer, no periodic model files.
    for run in (a_run, b_run):
        left = sorted(p.name for p in (run / "checkpoints").iterdir())
        assert "latest.zip" in left and not [p for p in left if "replay" in p or "_steps" in p]

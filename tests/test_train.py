"""train.py and sagin.evaluate end to end, in subprocesses with a tiny budget (CleanRL style)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
# A coarse channel knowledge map (121 samples, a 25 m map): each subprocess builds its own
# map in its temporary folder, and the default 1681-sample map costs about a minute per test.
TINY = [
    "--profile",
    "quick",
    "--set",
    "scenario.uav.count=2",
    "--set",
    "scenario.channel.num_realizations=2",
    "--set",
    "train.batch_size=40",
    "--set",
    "train.n_epochs=2",
    "--set",
    "train.episodes_per_update=1",
    "--set",
    "ckm.spacing_m=50",
    "--set",
    "ckm.map_spacing_m=25",
]


def _run(args: list[str], cwd: Path, timeout: int = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.slow
def test_train_resume_and_evaluate(tmp_path):
    logdir = tmp_path / "logs"
    proc = _run(
        [
            str(ROOT / "train.py"),
            "--algo",
            "mappo-rbhr-csi",
            *TINY,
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
        ],
        tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    (run,) = logdir.iterdir()
    for name in (
        "config.yaml",
        "run.json",
        "best_model.zip",
        "final_model.zip",
        "checkpoints/latest.zip",
        "checkpoints/model_80_steps.zip",
    ):
        assert (run / name).is_file(), name
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["scenario"]["uav"]["count"] == 2 and cfg["train"]["episodes"] == 2
    assert json.loads((run / "run.json").read_text())["algo"] == "mappo-rbhr-csi"
    tb_runs = sorted(p.name for p in (run / "tb").iterdir())
    assert tb_runs == ["train_1"]

    from policies import MAPPO

    model = MAPPO.load(run / "checkpoints" / "latest.zip", device="cpu")
    assert model.num_timesteps == 2 * 40 * 2

    # Resume: the step counter continues and TensorBoard keeps one curve.
    proc = _run(
        [
            str(ROOT / "train.py"),
            "--resume",
            str(run),
            "--episodes",
            "3",
            "--no-progress",
            "--eval-every",
            "1",
            "--eval-episodes",
            "1",
        ],
        tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert "resuming" in proc.stdout and "at 160 of 240" in proc.stdout
    model = MAPPO.load(run / "final_model.zip", device="cpu")
    assert model.num_timesteps == 3 * 40 * 2
    # The run's files say what it became, and where it came from.
    assert yaml.safe_load((run / "config.yaml").read_text())["train"]["episodes"] == 3
    meta = json.loads((run / "run.json").read_text())
    assert meta["device"] == "cpu" and set(meta["provenance"]) >= {"git_commit", "packages"}
    assert meta["provenance"]["packages"]["stable-baselines3"]
    (resume,) = meta["resumes"]
    assert resume["episodes"] == 3 and resume["device"] == "cpu"
    assert sorted(p.name for p in (run / "tb").iterdir()) == ["train_1"]

    # Evaluation on the true channel, with the random masked policy on the same seeds.
    out = tmp_path / "eval"
    proc = _run(
        ["-m", "sagin.evaluate", str(run), "--episodes", "2", "--random", "--out", str(out)], ROOT
    )
    assert proc.returncode == 0, proc.stderr
    assert "ratio mappo-rbhr-csi / random" in proc.stdout
    rows = (out / "evaluation.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 2 * 2
    see = np.array([float(r.split(",")[2]) for r in rows[1:]])
    assert np.all(np.isfinite(see)) and np.all(see > 0)
    for png in ("trajectories_mappo-rbhr-csi.png", "ma_random-masked.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_train_rejects_bad_input(tmp_path):
    proc = _run(
        [str(ROOT / "train.py"), "--set", "train.gamma=2", "--logdir", str(tmp_path)], tmp_path
    )
    assert proc.returncode == 2 and "train.gamma" in proc.stderr and "Traceback" not in proc.stderr
    proc = _run(
        [str(ROOT / "train.py"), "--resume", str(tmp_path), "--set", "train.gamma=0.9"], tmp_path
    )
    assert proc.returncode == 2 and "--resume" in proc.stderr
    proc = _run(["-m", "sagin.evaluate", str(tmp_path / "nothing")], ROOT)
    assert proc.returncode == 2 and "neither a run folder" in proc.stderr
    for flag in ("--torch-threads", "--learner-threads"):
        proc = _run([str(ROOT / "train.py"), flag, "0", "--logdir", str(tmp_path)], tmp_path)
        assert proc.returncode == 2 and flag in proc.stderr and ">= 1" in proc.stderr
        assert "Traceback" not in proc.stderr


def test_each_seed_trains_on_its_own_block_of_missions(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from sagin.env.missions import TRAIN_SEED, TRAIN_SEED_STRIDE

    logdir = tmp_path / "logs"
    args = [str(ROOT / "train.py"), "--algo", "mappo-rbhr-csi", *TINY, "--episodes", "2"]
    args += ["--seed", "3", "--eval-episodes", "1", "--logdir", str(logdir), "--no-progress"]
    proc = _run(args, tmp_path)
    assert proc.returncode == 0, proc.stderr
    (run,) = logdir.iterdir()
    first = TRAIN_SEED + 3 * TRAIN_SEED_STRIDE
    assert json.loads((run / "run.json").read_text())["training_missions"] == [first, first + 1]
    (events,) = (run / "tb").rglob("events*")
    acc = EventAccumulator(str(events))
    acc.Reload()
    flown = [int(e.value) for e in acc.Scalars("swarm/mission_seed")]
    assert flown == [first, first + 1]


def test_train_refuses_a_budget_of_partial_updates(tmp_path):
    args = [str(ROOT / "train.py"), "--profile", "quick", "--episodes", "6"]
    args += ["--logdir", str(tmp_path)]
    proc = _run(args, tmp_path)
    assert proc.returncode == 2 and "train.episodes_per_update" in proc.stderr
    assert "Traceback" not in proc.stderr and not any(tmp_path.iterdir())


def test_train_refuses_ppo_actor_options_for_maddpg(tmp_path):
    for key in ("train.link_head=per_bs", "train.actor_input=global"):
        args = [str(ROOT / "train.py"), "--algo", "maddpg-csi", "--set", key]
        proc = _run([*args, "--logdir", str(tmp_path)], tmp_path)
        assert proc.returncode == 2 and key.split("=")[0] in proc.stderr, proc.stderr
        assert "Traceback" not in proc.stderr and not any(tmp_path.iterdir())


def test_save_atomic_keeps_the_old_file_when_the_save_dies(tmp_path):
    from policies.callbacks import save_atomic

    target = tmp_path / "best_model.zip"
    save_atomic(target, lambda p: p.write_bytes(b"old model"))
    assert target.read_bytes() == b"old model"

    def dies(p: Path) -> None:  # a kill in the middle of writing
        p.write_bytes(b"half a ne")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        save_atomic(target, dies)
    assert target.read_bytes() == b"old model"
    assert not (tmp_path / "best_model.tmp.zip").exists()  # cleaned up (a kill -9 leaves it:
    # never a model, test_evaluate_never_loads_a_temporary_checkpoint)


def test_evaluate_never_loads_a_temporary_checkpoint(tmp_path):
    import os

    from sagin.env.missions import resolve_run

    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yaml").write_text("{}\n")  # every key at its default
    (run / "run.json").write_text(json.dumps({"algo": "mappo-rbhr-ckm"}))
    good = run / "checkpoints" / "model_800_steps.zip"
    good.write_bytes(b"x")
    tmp = run / "checkpoints" / "latest.tmp.zip"
    tmp.write_bytes(b"partial")
    os.utime(good, (1, 1))  # the temporary file is the newest
    assert resolve_run(run).model_path == good


def test_atomic_checkpoint_callback_refuses_what_it_does_not_save():
    from policies.callbacks import AtomicCheckpointCallback

    with pytest.raises(ValueError, match="model only"):
        AtomicCheckpointCallback(10, "x", save_replay_buffer=True)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--device", "banana"], "not a torch device"),
        (["--device", "cuda:7"], "--device cuda:7"),
        (["--set", "scenario.seed=-1"], "scenario.seed"),
    ],
)
def test_train_refuses_bad_devices_and_seeds_without_a_run_folder(tmp_path, args, message):
    logdir = tmp_path / "logs"
    proc = _run([str(ROOT / "train.py"), *TINY, "--logdir", str(logdir), *args], tmp_path, 120)
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and "Traceback" not in proc.stderr
    assert not logdir.exists()


def test_evaluate_refuses_bad_flags_and_a_truncated_model(tmp_path):
    from sagin.evaluate import main as evaluate_main

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text("{}\n")
    (run / "run.json").write_text(json.dumps({"algo": "mappo-rbhr-ckm"}))
    (run / "best_model.zip").write_bytes(b"PK\x03\x04 a model cut short")
    out = tmp_path / "eval"
    assert evaluate_main([str(run), "--episodes", "0", "--out", str(out)]) == 2
    assert evaluate_main([str(run), "--seed", "-5", "--out", str(out)]) == 2
    assert evaluate_main([str(run), "--no-plots", "--out", str(out)]) == 2
    assert not out.exists()  # no nan result written


KILL_ALGOS = {
    # With weight averaging, which leaves the training itself unchanged: the running mean is
    # saved with the samples and continues on resume, and the last iterate is compared too.
    "mappo": ["--set", "train.average_from=0.0", "--set", "train.average_every=1"],
    # The replay buffer saved with every checkpoint (--checkpoint-every 1), as exactness needs.
    "maddpg": ["--algo", "maddpg-csi", "--checkpoint-every", "1", "--set", "maddpg.batch_size=16",
               "--set", "maddpg.learning_starts=40"],
    # DDPG's schedule: updates inside a mission, between two checkpoints.
    "maddpg-per-slot": ["--algo", "maddpg-csi", "--checkpoint-every", "1",
                        "--set", "maddpg.batch_size=16", "--set", "maddpg.learning_starts=40",
                        "--set", "maddpg.train_freq_unit=slot"],
}  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("algo", list(KILL_ALGOS))
def test_a_killed_and_resumed_run_ends_bit_identical_to_an_uninterrupted_one(tmp_path, algo):
    import signal
    import time
    import zipfile

    import torch

    from policies import MADDPG, MAPPO

    cls = MADDPG if algo.startswith("maddpg") else MAPPO
    common = [str(ROOT / "train.py"), *TINY, *KILL_ALGOS[algo], "--episodes", "3",
              "--eval-every", "1", "--eval-episodes", "1", "--no-progress"]  # fmt: skip
    proc = _run([*common, "--logdir", str(tmp_path / "whole")], tmp_path)
    assert proc.returncode == 0, proc.stderr
    (whole,) = (tmp_path / "whole").iterdir()

    # The same run, killed (SIGKILL) once the checkpoint after its second mission is on disk.
    logdir = tmp_path / "part"
    victim = subprocess.Popen(
        [sys.executable, *common, "--logdir", str(logdir)],
        cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    deadline = time.monotonic() + 300
    rng = None
    while time.monotonic() < deadline and victim.poll() is None:
        found = list(logdir.glob("*/checkpoints/latest.zip"))  # written after latest_rng.npz
        if found:
            try:
                with zipfile.ZipFile(found[0]) as zf:
                    if json.loads(zf.read("data"))["num_timesteps"] == 2 * 40 * 2:
                        rng = found[0].with_name("latest_rng.npz")
                        break
            except (OSError, ValueError, KeyError, zipfile.BadZipFile):
                pass  # being replaced
        time.sleep(0.01)
    victim.send_signal(signal.SIGKILL)
    victim.wait()
    assert rng is not None, "the run ended before its second checkpoint was seen"
    part = rng.parents[1]
    assert not (part / "final_model.zip").exists()
    proc = _run([str(ROOT / "train.py"), "--resume", str(part), "--no-progress",
                 "--eval-every", "1", "--eval-episodes", "1"], tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "samples differently" not in proc.stdout, proc.stdout
    names = ["final_model.zip", "best_model.zip"]
    if algo == "mappo":
        names.append("last_iterate_model.zip")
    for name in names:
        a = cls.load(whole / name, device="cpu").policy.state_dict()
        b = cls.load(part / name, device="cpu").policy.state_dict()
        for key in a:
            assert torch.equal(a[key], b[key]), (name, key)
    assert json.loads((whole / "best_model.json").read_text()) == json.loads(
        (part / "best_model.json").read_text()
    )
    # TensorBoard: the same training points, the update before the kill included.
    from sagin.experiments.runfiles import read_scalars

    a, b = read_scalars(whole / "tb"), read_scalars(part / "tb")
    keys = ("train/value_loss", "train/approx_kl", "train/policy_gradient_loss")
    if algo.startswith("maddpg"):
        keys = tuple(k for k in a if k.startswith("train/"))
        assert keys
    for key in keys:
        np.testing.assert_array_equal(a[key][0], b[key][0], err_msg=key)  # steps
        np.testing.assert_array_equal(a[key][1], b[key][1], err_msg=key)  # values


def test_console_scripts_run_the_same_code():
    """``sagin-train`` etc. are installed with the package and point at the modules' mains."""
    from importlib.metadata import entry_points

    import train
    from sagin import evaluate
    from sagin.experiments import __main__ as experiments_main

    scripts = {ep.name: ep for ep in entry_points(group="console_scripts")}
    expected = {
        "sagin-train": train.main,
        "sagin-eval": evaluate.main,
        "sagin-experiments": experiments_main.main,
    }
    for name, fn in expected.items():
        assert name in scripts, f"{name} is not installed (pip install -e .)"
        assert scripts[name].load() is fn
    for name in ("sagin-ckm", "sagin-ao"):
        assert callable(scripts[name].load())


def test_training_prints_progress_in_missions(tmp_path):
    proc = _run([str(ROOT / "train.py"), *TINY, "--episodes", "2", "--eval-every", "2",
                 "--eval-episodes", "1", "--logdir", str(tmp_path)], tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    lines = [x for x in proc.stdout.splitlines() if x.startswith("mission")]
    assert len(lines) == 2 and "2/2 (100 %)" in lines[-1]
    assert "missions/s" in lines[-1] and "ETA" in lines[-1] and "k bit/J" in lines[-1]


@pytest.mark.slow
def test_ctrl_c_stops_training_with_a_resume_line_and_no_traceback(tmp_path):
    import signal
    import time

    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "train.py"), *TINY, "--episodes", "50", "--no-progress",
         "--logdir", str(tmp_path / "logs")],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if list((tmp_path / "logs").glob("*/checkpoints/latest.zip")):
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "python train.py --resume" in err
    (latest,) = (tmp_path / "logs").glob("*/checkpoints/latest.zip")
    assert str(latest.parents[1]) in err


def _tiny_run(tmp_path: Path, episodes: int = 2) -> Path:
    """A finished tiny training run (MAPPO-RBHR-CSI on 2 UAVs) under ``tmp_path/logs``."""
    proc = _run([str(ROOT / "train.py"), "--algo", "mappo-rbhr-csi", *TINY, "--episodes",
                 str(episodes), "--eval-every", str(episodes), "--eval-episodes", "1",
                 "--logdir", str(tmp_path / "logs"), "--no-progress"], tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    (run,) = (tmp_path / "logs").iterdir()
    return run


def test_resume_refuses_a_config_that_is_not_the_checkpoints(tmp_path):
    """An edited config.yaml (2 -> 3 UAVs) is refused by name and changes nothing; the run's
    own configuration resumes, and a run from before the check (no checkpoints/config.yaml)
    resumes on its config.yaml with a note."""
    run = _tiny_run(tmp_path)
    cfg_file = run / "config.yaml"
    cfg = yaml.safe_load(cfg_file.read_text())
    assert yaml.safe_load((run / "checkpoints" / "config.yaml").read_text()) == cfg
    cfg["scenario"]["uav"]["count"] = 3
    cfg_file.write_text(yaml.safe_dump(cfg, sort_keys=False))
    before = {p: p.read_bytes() for p in (cfg_file, run / "run.json")}
    resume = [str(ROOT / "train.py"), "--resume", str(run), "--no-progress", "--eval-every", "1",
              "--eval-episodes", "1"]  # fmt: skip
    proc = _run([*resume, "--episodes", "3"], tmp_path)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "scenario.uav.count is 3" in proc.stderr and "trained with 2" in proc.stderr
    assert str(cfg_file) in proc.stderr
    assert {p: p.read_bytes() for p in before} == before  # nothing written
    # The run's own configuration (train.episodes aside) resumes; an old run without the copy
    # too, with a note, and the resume writes the copy.
    cfg["scenario"]["uav"]["count"] = 2
    cfg_file.write_text(yaml.safe_dump(cfg, sort_keys=False))
    (run / "checkpoints" / "config.yaml").unlink()
    proc = _run([*resume, "--episodes", "3"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "note: no" in proc.stdout and "at 160 of 240" in proc.stdout
    trained = yaml.safe_load((run / "checkpoints" / "config.yaml").read_text())
    assert trained["train"]["episodes"] == 3 and trained["scenario"]["uav"]["count"] == 2


def test_weight_averaging_makes_the_final_model_the_mean_of_the_late_checkpoints(tmp_path):
    import zipfile

    import torch

    from policies import MAPPO

    proc = _run([str(ROOT / "train.py"), *TINY, "--episodes", "4", "--eval-every", "4",
                 "--eval-episodes", "1", "--checkpoint-every", "1", "--set",
                 "train.average_from=0.5", "--set", "train.average_every=1", "--logdir",
                 str(tmp_path / "runs"), "--no-progress"], tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "the mean of 2 policies" in proc.stdout, proc.stdout
    (run,) = (tmp_path / "runs").iterdir()
    final = MAPPO.load(run / "final_model.zip", device="cpu").policy
    last = MAPPO.load(run / "last_iterate_model.zip", device="cpu").policy
    # Independently: the mean, in float64, of the policies saved after missions 3 and 4
    # (the samples past mission 0.5 * 4 = 2 fall on the checkpoints' steps).
    ckpts = [run / "checkpoints" / f"model_{m * 40 * 2}_steps.zip" for m in (3, 4)]
    states = [torch.load(zipfile.ZipFile(p).open("policy.pth"), weights_only=True) for p in ckpts]
    names = dict(final.named_parameters())
    assert names
    for name, param in names.items():
        want = sum(s[name].double() for s in states) / len(states)
        torch.testing.assert_close(param.detach().double(), want, rtol=1e-6, atol=1e-7)
    # The buffers (the critic's running return statistics) are the last iterate's.
    for (name, a), (_, b) in zip(final.named_buffers(), last.named_buffers(), strict=True):
        assert torch.equal(a, b), name
    assert any(
        not torch.equal(p, q) for p, q in zip(final.parameters(), last.parameters(), strict=True)
    ), "the average is the last iterate"

    # A tampered running mean is refused by name when the run is resumed.
    average = run / "checkpoints" / "latest_average.pt"
    assert average.is_file()
    average.write_bytes(b"not a torch file")
    proc = _run([str(ROOT / "train.py"), "--resume", str(run), "--episodes", "5",
                 "--no-progress"], tmp_path)  # fmt: skip
    assert proc.returncode == 2 and "latest_average.pt" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("value", ["1.0", "-0.1"])
def test_train_refuses_a_weight_averaging_start_outside_the_run(tmp_path, value):
    proc = _run([str(ROOT / "train.py"), *TINY, "--set", f"train.average_from={value}",
                 "--logdir", str(tmp_path)], tmp_path)  # fmt: skip
    assert proc.returncode == 2 and "train.average_from" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and not any(tmp_path.iterdir())


def test_weight_averaging_is_a_ppo_option_and_maddpg_says_it_keeps_its_last_iterate(tmp_path):
    proc = _run([str(ROOT / "train.py"), *TINY, "--algo", "maddpg-csi", "--episodes", "1",
                 "--eval-every", "1", "--eval-episodes", "1", "--set", "train.average_from=0.5",
                 "--set", "maddpg.learning_starts=40", "--set", "maddpg.batch_size=16",
                 "--logdir", str(tmp_path / "runs"), "--no-progress"], tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "train.average_from=0.5 applies to the PPO arms" in proc.stdout, proc.stdout
    (run,) = (tmp_path / "runs").iterdir()
    assert (run / "final_model.zip").is_file() and not (run / "last_iterate_model.zip").exists()


@pytest.mark.slow
def test_an_evaluation_with_the_refresh_records_every_refresh_setting(tmp_path):
    """``refresh.json`` beside a refreshed evaluation names every ``ckm.refresh`` setting it
    flew with (a transfer folder's only record of them)."""
    logdir = tmp_path / "logs"
    cache = ["--set", f"ckm.cache_dir={tmp_path / 'ckm'}", "--set", "ckm.spacing_m=50",
             "--set", "ckm.map_spacing_m=25"]  # fmt: skip
    proc = _run([str(ROOT / "train.py"), "--algo", "mappo-rbhr-ckm", *TINY, *cache,
                 "--episodes", "1", "--eval-every", "1", "--eval-episodes", "1",
                 "--logdir", str(logdir), "--no-progress"], tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    (run,) = logdir.iterdir()
    out = tmp_path / "eval"
    proc = _run(["-m", "sagin.evaluate", str(run), "--episodes", "2", "--no-plots",
                 "--out", str(out), *cache, "--set", "ckm.refresh.samples_per_slot=1",
                 "--set", "ckm.refresh.change_threshold=3",
                 "--set", "scenario.world_change.new_blockers=2"], tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    record = json.loads((out / "refresh.json").read_text())
    assert len(record["acquisitions_per_mission"]) == 2 and record["samples_per_slot"] == 1
    assert record["refresh"]["change_threshold"] == 3.0
    assert record["refresh"]["selection"] == "random"

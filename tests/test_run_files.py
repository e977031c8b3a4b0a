"""A run folder's files gone bad, and a full disk: every command line that reads or writes them
says in one line which file and what to do (exit 2, or 1 for the disk), never a traceback."""

from __future__ import annotations

import errno
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# A coarse channel knowledge map (121 samples, a 25 m map): each subprocess builds its own
# map in its temporary folder, and the default 1681-sample map costs about a minute per test.
TINY = ["--profile", "quick", "--set", "scenario.uav.count=2",
        "--set", "scenario.channel.num_realizations=2", "--set", "train.batch_size=40",
        "--set", "train.n_epochs=2", "--set", "train.episodes_per_update=1",
        "--set", "ckm.spacing_m=50", "--set", "ckm.map_spacing_m=25"]  # fmt: skip


def _train_argv(logdir: Path, episodes: int = 2) -> list[str]:
    return ["--algo", "mappo-rbhr-csi", *TINY, "--episodes", str(episodes), "--eval-every", "1",
            "--eval-episodes", "1", "--logdir", str(logdir), "--no-progress"]  # fmt: skip


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A finished tiny run: config.yaml, run.json, best/final models, checkpoints/latest.zip."""
    logdir = tmp_path_factory.mktemp("logs")
    proc = subprocess.run(
        [sys.executable, str(ROOT / "train.py"), *_train_argv(logdir)],
        cwd=logdir, capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    (run,) = logdir.iterdir()
    return run


def _truncate(path: Path) -> None:
    with open(path, "r+b") as fh:
        fh.truncate(path.stat().st_size // 2)


TAMPER: dict[str, tuple[Callable[[Path], None], str]] = {
    # (what is done to the run, the file the refusal must name; the model a command reads)
    "truncated model": (
        lambda run: [_truncate(run / m) for m in ("best_model.zip", "checkpoints/latest.zip")],
        "MODEL",
    ),
    "run.json not JSON": (lambda run: (run / "run.json").write_text("{"), "run.json"),
    "config.yaml not YAML": (
        lambda run: (run / "config.yaml").write_text("scenario: [\n"), "config.yaml"
    ),
}  # fmt: skip
COMMANDS: dict[str, tuple[Callable[[Path], list[str]], str]] = {
    # (argv, the model file the command reads)
    "sagin.evaluate": (
        lambda run: ["-m", "sagin.evaluate", str(run), "--episodes", "1", "--no-plots"],
        "best_model.zip",
    ),
    "sagin.plots": (lambda run: ["-m", "sagin.plots", str(run)], "best_model.zip"),
    "train.py --resume": (
        lambda run: [str(ROOT / "train.py"), "--resume", str(run), "--episodes", "3",
                     "--no-progress"],
        "latest.zip",
    ),
    "sagin.baselines.bound --along": (
        lambda run: ["-m", "sagin.baselines.bound", "--along", str(run), "--episodes", "1"],
        "best_model.zip",
    ),
}  # fmt: skip


@pytest.mark.parametrize("tamper", list(TAMPER))
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_bad_run_file_is_one_line_naming_it(trained, tmp_path, command, tamper):
    run = tmp_path / trained.name
    shutil.copytree(trained, run)
    spoil, named = TAMPER[tamper]
    spoil(run)
    argv, model = COMMANDS[command]
    proc = subprocess.run(
        [sys.executable, *argv(run)], cwd=ROOT, capture_output=True, text=True, timeout=600,
        check=False,
    )  # fmt: skip
    err = proc.stderr.strip()
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert (model if named == "MODEL" else named) in err and str(run) in err, err


def test_a_full_disk_while_checkpointing_names_the_file_and_how_to_resume(
    tmp_path, monkeypatch, capsys
):
    """The disk fills while SB3 writes the second latest.zip: one line naming it and the
    resume command (exit 1), the first latest.zip intact, and the resume it names works."""
    from stable_baselines3.common.base_class import BaseAlgorithm

    import train

    real_save = BaseAlgorithm.save
    saved: list[str] = []

    def save(self, path, *args, **kwargs):  # type: ignore[no-untyped-def]
        name = Path(path).name
        if name.startswith("latest") and "latest" in saved:
            with open(path, "wb") as fh:
                fh.write(b"PK")  # a few bytes, then the disk is full
            raise OSError(errno.ENOSPC, "No space left on device")
        saved.append(name.split(".")[0])
        return real_save(self, path, *args, **kwargs)

    monkeypatch.setattr(BaseAlgorithm, "save", save)
    assert train.main(_train_argv(tmp_path / "logs", episodes=3)) == 1
    err = capsys.readouterr().err.strip()
    (run,) = (tmp_path / "logs").iterdir()
    latest = run / "checkpoints" / "latest.zip"
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert f"cannot write {latest}: No space left on device" in err
    assert f"python train.py --resume {run}" in err
    assert not list(run.rglob("*.tmp*"))  # no partial file left
    monkeypatch.undo()
    assert train.main(["--resume", str(run), "--no-progress", "--eval-every", "1",
                       "--eval-episodes", "1"]) == 0  # fmt: skip
    assert (run / "final_model.zip").is_file()

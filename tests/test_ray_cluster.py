"""The Ray backend on a real two-node cluster that loses its worker node mid-run.

Both nodes run on this machine (``ray start --head`` and ``ray start --address`` with a temp
dir of its own), one CPU each, so the experiment's two runs land one per node. When the worker
node's run has written its first checkpoint, every process of that node is killed (SIGKILL: the
raylet, its workers and the training they run), as a lost machine would be. Ray reschedules the
lost run on the head node, where it continues its staged training from the checkpoint; the
experiment finishes with both runs once each, bit-identical to an uninterrupted run.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from sagin.experiments import run_experiment
from sagin.experiments.registry import Arm, Experiment
from sagin.experiments.runfiles import read_evaluation
from sagin.experiments.runner import execute_run, is_finished

pytestmark = pytest.mark.slow

# Two UAVs, two fast-fading draws, a coarse map: a mission takes well under a second.
TINY = (
    "scenario.uav.count=2",
    "scenario.channel.num_realizations=2",
    "train.batch_size=40",
    "train.n_epochs=2",
    "train.episodes=4",
    "train.episodes_per_update=1",
    "ckm.spacing_m=50",
    "ckm.map_spacing_m=25",
)
TRAIN_ARGS = ("--eval-every", "1", "--eval-episodes", "1", "--checkpoint-every", "1")
STEPS_PER_MISSION = 2 * 40  # U N agent-steps


def _ray_cli() -> str:
    ray_cli = Path(sys.executable).with_name("ray")
    if not ray_cli.is_file():
        pytest.skip("the `ray` command is not next to this Python")
    return str(ray_cli)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _processes() -> list[tuple[int, int, str]]:
    """(pid, parent pid, full command line) of every process, from /proc (``ps`` cuts the
    command line to 80 columns when its output is not a terminal)."""
    rows = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            args = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            ppid = int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue  # gone meanwhile
        rows.append((int(proc.name), ppid, args))
    return rows


def _node_processes(temp_dir: Path) -> set[int]:
    """Every process of the node started with ``temp_dir``: those naming it, and their
    descendants (the raylet's workers, and the training processes of their tasks)."""
    rows = _processes()
    found = {pid for pid, _, args in rows if str(temp_dir) in args}
    grew = True
    while grew:
        grew = False
        for pid, ppid, _ in rows:
            if ppid in found and pid not in found:
                found.add(pid)
                grew = True
    return found


def _checkpointed(staging: Path) -> bool:
    """A staged training has written its checkpoint after the first mission."""
    for latest in staging.glob("*/checkpoints/latest.zip"):
        try:
            with zipfile.ZipFile(latest) as zf:
                if json.loads(zf.read("data"))["num_timesteps"] >= STEPS_PER_MISSION:
                    return True
        except (OSError, ValueError, KeyError, zipfile.BadZipFile):
            pass  # being replaced
    return False


def test_an_experiment_survives_losing_a_node_of_a_two_node_cluster(tmp_path):
    ray = pytest.importorskip("ray", reason="the Ray backend is optional: pip install 'sagin[ray]'")
    from sagin.experiments import RayBackend

    ray_cli = _ray_cli()
    exp = Experiment(
        "tiny", "Fig. t", "tiny", lambda profile: (Arm("a", "mappo-rbhr-csi", "learned"),), "curves"
    )  # type: ignore[arg-type]
    specs = [
        s._replace(eval_episodes=1)
        for s in exp.runs("quick", 2, extra_overrides=TINY, train_args=TRAIN_ARGS)
    ]
    # Short paths: Ray's Unix sockets live under the temp dir (a 107-character limit).
    short = Path(tempfile.mkdtemp(prefix="sagin-ray-", dir="/tmp"))
    head_dir, worker_dir = short / "h", short / "w"
    port = _free_port()
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    common = ["--num-cpus", "1", "--disable-usage-stats"]
    root = tmp_path / "exp"
    killed: list[int] = []

    victim: list[str] = []

    def lose_the_worker_node() -> None:
        """Once the run that the worker node executes has checkpointed its first mission (the
        run's lock file holds its owner's pid), kill every process of that node."""
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline and not victim:
            node = _node_processes(worker_dir)
            for spec in specs:
                try:
                    owner = int((root / ".staging" / f"{spec.run_name}.lock").read_text())
                except (OSError, ValueError):
                    continue  # not started yet, or being written
                if owner in node and _checkpointed(root / ".staging" / spec.run_name):
                    for pid in node:
                        try:
                            os.kill(pid, signal.SIGKILL)
                        except ProcessLookupError:
                            pass
                    killed.extend(node)
                    victim.append(spec.run_name)
                    break
            time.sleep(0.05)

    try:
        subprocess.run(
            [ray_cli, "start", "--head", "--port", str(port), "--temp-dir", str(head_dir),
             "--include-dashboard", "false", *common],
            check=True, env=env, capture_output=True, timeout=180,
        )  # fmt: skip
        subprocess.run(
            [ray_cli, "start", "--address", f"127.0.0.1:{port}", "--temp-dir", str(worker_dir),
             *common],
            check=True, env=env, capture_output=True, timeout=180,
        )  # fmt: skip
        killer = threading.Thread(target=lose_the_worker_node, daemon=True)
        killer.start()
        report = run_experiment(
            exp, specs, root, RayBackend(address=f"127.0.0.1:{port}"), "quick", progress=False
        )
        killer.join(timeout=1)
    finally:
        if ray.is_initialized():
            ray.shutdown()
        for temp in (worker_dir, head_dir):
            for pid in _node_processes(temp):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        shutil.rmtree(short, ignore_errors=True)
    assert killed, "the worker node was never lost"
    assert not report.failed, report.failed

    # Nothing lost, nothing duplicated: each run finished once, and only the worker node's
    # continued its staged training after the loss.
    assert sorted(p.name for p in root.iterdir() if not p.name.startswith(".")) == sorted(
        [s.run_name for s in specs] + ["results"]
    )
    resumed = []
    for spec in specs:
        run = root / spec.run_name
        assert is_finished(run)
        done = json.loads((run / "done.json").read_text())
        if done["resumed"]:
            resumed.append(spec.run_name)
            assert "continuing the interrupted training" in (run / "log.txt").read_text()
    assert resumed == victim, (resumed, victim)

    # The continued run ends as an uninterrupted one: the same models, training curve and
    # evaluation.
    from policies import MAPPO

    (spec,) = [s for s in specs if s.run_name == resumed[0]]
    whole = tmp_path / "whole"
    assert execute_run(spec, whole).ok
    a_run, b_run = whole / spec.run_name, root / spec.run_name
    for name in ("final_model.zip", "best_model.zip"):
        a = MAPPO.load(a_run / name, device="cpu").policy.state_dict()
        b = MAPPO.load(b_run / name, device="cpu").policy.state_dict()
        for key in a:
            assert (a[key] == b[key]).all(), (name, key)
    assert (a_run / "training.csv").read_text() == (b_run / "training.csv").read_text()
    np.testing.assert_array_equal(
        read_evaluation(a_run / "evaluation" / "evaluation.csv"),
        read_evaluation(b_run / "evaluation" / "evaluation.csv"),
    )

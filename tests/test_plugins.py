"""Extension without editing the package: a plugin (examples/maskable_ppo.py) registers an
algorithm, a variant and an arm; train.py, sagin.evaluate and sagin.experiments then use it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from sb3_contrib import MaskablePPO

from policies import factory
from sagin import plugins, variants
from sagin.env.swarm import EnvOptions
from sagin.experiments import registry

ROOT = Path(__file__).resolve().parents[1]
# A coarse channel knowledge map (121 samples, a 25 m map): each subprocess builds its own
# map in its temporary folder, and the default 1681-sample map costs about a minute per test.
TINY = ["--profile", "quick", "--set", "scenario.uav.count=2",
        "--set", "scenario.channel.num_realizations=2", "--set", "train.batch_size=40",
        "--set", "train.n_epochs=2", "--set", "train.episodes_per_update=1",
        "--set", "ckm.spacing_m=50", "--set", "ckm.map_spacing_m=25"]  # fmt: skip


def _run(args: list[str], cwd: Path, plugin: str = "examples.maskable_ppo"):
    env = {**os.environ, plugins.ENV_VAR: plugin, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600,
        check=False,
    )  # fmt: skip


@pytest.mark.slow
def test_a_plugin_algorithm_trains_evaluates_and_is_an_arm(tmp_path):
    proc = _run([str(ROOT / "train.py"), "--algo", "maskable-ppo-csi", *TINY, "--episodes", "2",
                 "--eval-every", "1", "--eval-episodes", "1", "--no-progress",
                 "--logdir", str(tmp_path / "logs")], tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    (run,) = (tmp_path / "logs").iterdir()
    assert MaskablePPO.load(run / "final_model.zip", device="cpu").num_timesteps == 160
    proc = _run(["-m", "sagin.evaluate", str(run), "--episodes", "1", "--no-plots"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "maskable-ppo-csi: SEE" in proc.stdout
    proc = _run(["-m", "sagin.experiments", "compare", "--profile", "quick", "--seeds", "1",
                 "--only", "maskable-ppo-csi", "--dry-run", "--root", str(tmp_path / "e")],
                ROOT)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "maskable-ppo-csi__s0" in proc.stdout


def test_a_plugin_that_fails_to_load_stops_the_command_naming_it(tmp_path):
    proc = _run([str(ROOT / "train.py"), "--help"], tmp_path, plugin="examples.no_such_plugin")
    assert proc.returncode == 2
    assert "examples.no_such_plugin" in proc.stderr and "SAGIN_PLUGINS" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_registries_refuse_a_name_twice(monkeypatch):
    monkeypatch.setattr(factory, "_ALGORITHMS", dict(factory._ALGORITHMS))
    monkeypatch.setattr(variants, "VARIANTS", dict(variants.VARIANTS))
    monkeypatch.setattr(registry, "EXTRA_ARMS", {})
    with pytest.raises(ValueError, match="already registered"):
        factory.register_algorithm("mappo", MaskablePPO, lambda env, cfg, opts: None)  # type: ignore[arg-type,return-value]
    with pytest.raises(ValueError, match="already registered"):
        variants.register_variant(variants.Variant("mappo-rbhr-csi", "mappo", EnvOptions()))
    with pytest.raises(ValueError, match="exists already"):
        registry.register_arm("compare", registry.Arm("ao-joint-csi", "ao-joint-csi", "ao"))
    with pytest.raises(ValueError, match="unknown experiment"):
        registry.register_arm("nothing", registry.Arm("x", "x", "learned"))
    registry.register_arm("compare", registry.Arm("new-arm", "mappo-rbhr-csi", "learned"))
    labels = [a.label for a in registry.EXPERIMENTS["compare"].all_arms("quick")]
    assert labels[-1] == "new-arm"


@pytest.mark.slow
def test_the_tutorial_runs_and_draws_its_figures(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "tutorial.py"), "--out", str(tmp_path),
         "--missions", "2", "--eval-missions", "1"],
        cwd=tmp_path, capture_output=True, text=True, timeout=600, check=False,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "MAPPO-RBHR-CKM: SEE" in proc.stdout and "Greedy-CKM: SEE" in proc.stdout
    for name in ("scenario.png", "trajectories.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def _cheap(tmp_path: Path) -> list[str]:
    """A quick-profile world small enough to build its map and fly a mission in seconds."""
    return ["--profile", "quick", "--set", "scenario.uav.count=2",
            "--set", "scenario.channel.num_realizations=2", "--set", "ckm.spacing_m=50",
            "--set", "ckm.map_spacing_m=10",
            "--set", f"ckm.cache_dir={tmp_path / 'ckm'}"]  # fmt: skip


def _commands(tmp_path: Path) -> dict[str, list[str]]:
    """Each command line with arguments it would run with (the plugin is loaded first)."""
    cheap = _cheap(tmp_path)
    one = ["--episodes", "1", "--out", str(tmp_path / "out")]
    return {
        "train.py": [str(ROOT / "train.py"), "--algo", "mappo-rbhr-csi", *TINY, "--episodes",
                     "1", "--logdir", str(tmp_path / "logs"), "--no-progress"],
        "sagin.evaluate": ["-m", "sagin.evaluate", str(tmp_path), "--no-plots"],
        "sagin.plots": ["-m", "sagin.plots", str(tmp_path)],
        "sagin.experiments": ["-m", "sagin.experiments", "list"],
        "sagin.baselines.bound": ["-m", "sagin.baselines.bound", *cheap, *one],
        "sagin.ckm": ["-m", "sagin.ckm", "build", *cheap],
        "sagin.baselines.ao": ["-m", "sagin.baselines.ao", "ao-joint-csi", *cheap, *one,
                               "--no-plots", "--set", "ao.restarts=1", "--set", "ao.iterations=1"],
        "sagin.baselines.greedy": ["-m", "sagin.baselines.greedy", *cheap, *one],
    }  # fmt: skip


@pytest.mark.parametrize(
    "command",
    ["train.py", "sagin.evaluate", "sagin.plots", "sagin.experiments", "sagin.baselines.bound",
     "sagin.ckm", "sagin.baselines.ao", "sagin.baselines.greedy"],
)  # fmt: skip
def test_every_command_line_refuses_a_plugin_that_fails_to_load(tmp_path, command):
    proc = _run(_commands(tmp_path)[command], tmp_path, plugin="examples.no_such_plugin")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "examples.no_such_plugin" in proc.stderr and "SAGIN_PLUGINS" in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("command", ["sagin.ckm", "sagin.baselines.ao", "sagin.baselines.greedy"])
def test_a_plugin_channel_model_runs_in_the_baselines_and_the_map_builder(tmp_path, command):
    """The documented examples.rayleigh_channel is a channel model for every command, not
    only for train.py."""
    argv = [*_commands(tmp_path)[command], "--set", "scenario.channel.model=rayleigh"]
    proc = _run(argv, tmp_path, plugin="examples.rayleigh_channel")
    assert proc.returncode == 0, proc.stderr

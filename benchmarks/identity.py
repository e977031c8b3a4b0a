"""Fingerprints of what a refactor must not change: ``python benchmarks/identity.py OUT.json``.

Run it before and after a change that should move code without changing behaviour (it
imports the checkout it sits in, not the one the environment was installed from), then
compare the two files (``python benchmarks/identity.py --compare BEFORE.json AFTER.json``).
Each entry is a SHA-256 over raw float64/int64 bytes, so "equal" means bit-identical:

* ``env/<variant>``: one ``quick`` mission of :class:`~sagin.env.swarm.SwarmEnv` for every
  registered variant's options, random masked actions from a fixed generator: observations
  (``local`` and ``global``), masks, rewards, the info's bits and joules, the history;
* ``train/<variant>``: ``train.py --profile quick --episodes 8`` (the best and the final
  model's parameters, tensor by tensor) and ``python -m sagin.evaluate`` of it on 2 missions;
* ``ao/<variant>``, ``greedy``: one mission's per-mission evaluation rows (SEE, bits, joules).

It takes about 3-5 minutes on one core (the quick profile's channel map is built once into
``logs/ckm`` if it is not cached).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import csv
import hashlib
import io
import json
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's sagin, as the subprocesses (cwd=ROOT) import
TRAINED = ("mappo-rbhr-ckm", "ippo-csi", "maddpg-csi")
AO = ("ao-joint-csi", "ao-fpa-csi")


def _digest(arrays: list[np.ndarray]) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def env_fingerprints() -> dict[str, str]:
    """One quick mission per variant's environment options."""
    from sagin.ckm.map import load_or_build
    from sagin.config import load_config
    from sagin.env.actions import random_masked_actions
    from sagin.env.swarm import SwarmEnv
    from sagin.phy.scenario import build_scenario
    from sagin.variants import VARIANTS

    cfg = load_config("quick")
    scenario = build_scenario(cfg.scenario)
    ckm = load_or_build(scenario, cfg.ckm)
    out = {}
    for name, variant in VARIANTS.items():
        env = SwarmEnv(cfg, variant.env_options(cfg, true_metrics=True), scenario=scenario, ckm=ckm)
        rng = np.random.default_rng(7)
        obs, _ = env.reset(seed=20000)
        arrays = [obs["local"], obs["global"]]
        done = False
        while not done:
            masks = env.action_masks()
            a = random_masked_actions(masks, env.layout.nvec, rng)
            obs, rewards, _, done, info = env.step(a)
            arrays += [masks, a, obs["local"], obs["global"], np.asarray(rewards)]
            numeric = [k for k in sorted(info) if isinstance(info[k], (int, float, np.ndarray))]
            arrays += [np.asarray(info[k], dtype=np.float64) for k in numeric if k != "episode"]
        arrays += [np.asarray(v) for _, v in sorted(env.history().items())]
        out[f"env/{name}"] = _digest(arrays)
    return out


def _model_params(path: Path) -> str:
    import torch

    with zipfile.ZipFile(path) as zf:
        state = torch.load(io.BytesIO(zf.read("policy.pth")), map_location="cpu")
    return _digest([state[k].detach().cpu().numpy() for k in sorted(state)])


def _evaluation(path: Path) -> str:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    cols = [c for c in rows[0] if c not in ("policy", "wall_s") and not c.endswith("_s")]
    return _digest([np.array([float(r[c]) for r in rows]) for c in cols if _numeric(rows, c)])


def _numeric(rows: list[dict[str, str]], col: str) -> bool:
    try:
        [float(r[col]) for r in rows]
    except ValueError:
        return False
    return True


def _run(argv: list[str]) -> None:
    r = subprocess.run([sys.executable, *argv], cwd=ROOT, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")


def run_fingerprints(tmp: Path) -> dict[str, str]:
    """Short trainings, their evaluation, and AO and Greedy on one mission."""
    out = {}
    for algo in TRAINED:
        logdir = tmp / algo
        _run(["train.py", "--profile", "quick", "--algo", algo, "--episodes", "8", "--seed", "0",
              "--logdir", str(logdir), "--no-progress", "--eval-every", "4",
              "--eval-episodes", "2"])  # fmt: skip
        (run,) = [p for p in logdir.iterdir() if p.is_dir()]
        _run(["-m", "sagin.evaluate", str(run), "--episodes", "2", "--seed", "20000",
              "--no-plots", "--out", str(run / "ev")])  # fmt: skip
        out[f"train/{algo}/final"] = _model_params(run / "final_model.zip")
        out[f"train/{algo}/best"] = _model_params(run / "best_model.zip")
        out[f"train/{algo}/evaluation"] = _evaluation(run / "ev" / "evaluation.csv")
    for ao in AO:
        _run(["-m", "sagin.baselines.ao", ao, "--profile", "quick", "--episodes", "1",
              "--eval-seed", "20000", "--no-plots", "--out", str(tmp / ao)])  # fmt: skip
        out[f"ao/{ao}"] = _evaluation(tmp / ao / "evaluation" / "evaluation.csv")
    _run(["-m", "sagin.baselines.greedy", "--profile", "quick", "--episodes", "1",
          "--eval-seed", "20000", "--out", str(tmp / "greedy")])  # fmt: skip
    out["greedy"] = _evaluation(tmp / "greedy" / "evaluation" / "evaluation.csv")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", help="JSON file to write the fingerprints to")
    ap.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"))
    ap.add_argument("--env-only", action="store_true", help="only the env fingerprints (fast)")
    args = ap.parse_args(argv)
    if args.compare:
        before, after = (json.loads(Path(p).read_text()) for p in args.compare)
        differ = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
        for k in differ:
            print(f"DIFFERS {k}: {before.get(k)} -> {after.get(k)}")
        equal = sum(before[k] == after[k] for k in before.keys() & after.keys())
        print(f"{equal} equal, {len(differ)} differ or are missing on one side")
        return 1 if differ else 0
    if args.out is None:
        ap.error("give OUT.json or --compare BEFORE AFTER")
    prints = env_fingerprints()
    if not args.env_only:
        with tempfile.TemporaryDirectory() as tmp:
            prints |= run_fingerprints(Path(tmp))
    Path(args.out).write_text(json.dumps(prints, indent=2) + "\n")
    for k, v in prints.items():
        print(f"{v}  {k}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""MPE simple_spread side by side: our MAPPO, SuperSuit + SB3 PPO and BenchMARL's MAPPO.

    python benchmarks/mpe_spread.py                      # 3 seeds x 3 arms, --frames each
    python benchmarks/mpe_spread.py --smoke --out /tmp/mpe   # a few seconds per run

``simple_spread_v3`` (mpe2), N = 3, discrete actions, 25 cycles. Every run is its own
subprocess on one torch thread, so its wall time is its own; the arms share one budget and
one set of settings (:class:`examples.train_mpe.SpreadRun`):

* ``sagin-mappo``: the project's MAPPO on :class:`~policies.wrappers.ParallelEnvVec`, shared
  actor on the agent's observation, centralized critic on ``[state(), own observation]``;
* ``supersuit-ppo``: SB3's PPO on SuperSuit's ``pettingzoo_env_to_vec_env_v1`` +
  ``concat_vec_envs_v1`` (parameter sharing, a critic on the agent's own observation: the
  path SB3 users take today);
* ``benchmarl-mappo``: BenchMARL's MAPPO on TorchRL's ``PettingZooWrapper`` of the same env,
  critic on ``state()``; run by the BenchMARL environment's interpreter
  (``--benchmarl-python``, built by ``make .venv-benchmarl/.installed`` plus the ``[mpe]``
  extra), skipped with a note where it is missing.

Same for all: frames (env steps of the team; SB3 counts ``N`` per frame), ``copies`` envs
side by side, ``frames_per_batch`` per update, ``minibatches`` per epoch, ``n_epochs``,
learning rate, gamma, GAE lambda, clip 0.2, entropy 0.01, value-loss weight 0.5, gradient
norm 0.5, actor and critic MLPs ``hidden`` with Tanh. What differs is each library's own:
our MAPPO's value normalization and clipped value loss, the critic's inputs above, and
each library's initialization and Adam epsilon.

The metric is an agent's episode return (25 steps) averaged over agents and over the
episodes that end in the last tenth of the frames; the table gives its mean over seeds with
a Student-t 95 % CI, and the mean wall time. ``runs.csv`` (one row per run) and
``summary.md`` are written to ``--out`` (``results/mpe``).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # examples/ is not installed with the package
sys.path.insert(0, str(ROOT / "benchmarks"))  # mpe_spread_benchmarl, the BenchMARL arm

from examples.train_mpe import SpreadRun, make_env  # noqa: E402

ARMS = ("sagin-mappo", "supersuit-ppo", "benchmarl-mappo")
"""The compared methods, in the table's order."""

SMOKE = SpreadRun(frames=400, copies=2, frames_per_batch=200, minibatches=2, n_epochs=2)
"""``--smoke``: two updates per run."""

DEFAULT_BENCHMARL_PYTHON = ROOT / ".venv-benchmarl" / "bin" / "python"
"""The BenchMARL environment's interpreter (Makefile: ``.venv-benchmarl``)."""


def _tail_mean(returns: list[tuple[float, float]], frames: float) -> float:
    """Mean of the returns of the episodes that ended in the last tenth of ``frames``
    (all of them if none did)."""
    last = [r for f, r in returns if f > 0.9 * frames] or [r for _, r in returns]
    return sum(last) / len(last) if last else math.nan


def run_sagin_mappo(run: SpreadRun) -> dict[str, float]:
    """Our MAPPO (:func:`examples.train_mpe.train`)."""
    from examples.train_mpe import train

    return train(replace(run, algo="mappo"))


def run_supersuit_ppo(run: SpreadRun) -> dict[str, float]:
    """SB3 PPO on SuperSuit's parameter-sharing vector env."""
    import supersuit as ss
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecMonitor

    start = time.perf_counter()
    venv = ss.pettingzoo_env_to_vec_env_v1(make_env(run.num_agents))
    venv = ss.concat_vec_envs_v1(venv, run.copies, num_cpus=0, base_class="stable_baselines3")
    # SuperSuit's ConcatVecEnv has no seed(), which SB3 calls for PPO(seed=...): seed the
    # generators and the envs' first reset here (PPO's own reset then continues them).
    set_random_seed(run.seed)
    venv.venv.reset(seed=run.seed)
    venv = VecMonitor(venv)
    n_steps = max(1, run.frames_per_batch // run.copies)
    hidden = list(run.hidden)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=n_steps,
        batch_size=max(1, n_steps * venv.num_envs // run.minibatches),
        n_epochs=run.n_epochs,
        learning_rate=run.learning_rate,
        gamma=run.gamma,
        gae_lambda=run.gae_lambda,
        ent_coef=run.ent_coef,
        policy_kwargs={"net_arch": {"pi": hidden, "vf": hidden}, "activation_fn": torch.nn.Tanh},
        device="cpu",
    )
    n = run.num_agents
    returns: list[tuple[float, float]] = []

    def record(locals_: dict[str, Any], _: Any) -> bool:
        for info in locals_["infos"]:
            if "episode" in info:
                returns.append((model.num_timesteps / n, float(info["episode"]["r"])))
        return True

    model.learn(run.frames * n, callback=record)
    frames = model.num_timesteps / n
    wall = time.perf_counter() - start
    return {"mean_return": _tail_mean(returns, frames), "frames": frames, "wall_s": wall}


def run_benchmarl_mappo(run: SpreadRun) -> dict[str, float]:
    """BenchMARL's MAPPO (:mod:`mpe_spread_benchmarl`, BenchMARL's environment only)."""
    from mpe_spread_benchmarl import train  # benchmarks/, beside this file

    return train(run)


RUNNERS: dict[str, Callable[[SpreadRun], dict[str, float]]] = {
    "sagin-mappo": run_sagin_mappo,
    "supersuit-ppo": run_supersuit_ppo,
    "benchmarl-mappo": run_benchmarl_mappo,
}


def run_in_subprocess(arm: str, run: SpreadRun, python: str) -> dict[str, Any]:
    """One (arm, seed) run in a fresh ``python`` on one torch thread; its result row, or
    a row with ``error`` set when it failed."""
    cmd = [python, str(Path(__file__).resolve()), "--one", arm, "--run", json.dumps(asdict(run))]
    env = {
        **os.environ,
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
    }
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT, check=False)
    row: dict[str, Any] = {"arm": arm, "seed": run.seed}
    lines = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
        return {**row, "error": f"exit {proc.returncode}: {tail[0][:200]}"}
    return {**row, **json.loads(lines[-1][len("RESULT ") :])}


def mean_ci95(x: Sequence[float]) -> tuple[float, float]:
    """Mean and Student-t 95 % CI half-width (:func:`sagin.stats.mean_ci95`)."""
    from sagin.stats import mean_ci95 as ci

    return ci(list(x))


def summarize(rows: list[dict[str, Any]], run: SpreadRun, notes: list[str]) -> str:
    """The markdown table of ``rows``: per arm, mean return +- 95 % CI and mean wall time."""
    settings = {k: v for k, v in asdict(run).items() if k not in ("seed", "algo")}
    lines = [
        "# MPE simple_spread_v3 (N = 3, discrete, 25 cycles)",
        "",
        f"Written by `benchmarks/mpe_spread.py`; settings: `{json.dumps(settings)}`. "
        "Return: an agent's 25-step episode return, mean over agents and over the "
        "episodes of the last tenth of the frames; mean over seeds with a Student-t 95 % CI.",
        "",
        "| arm | seeds | frames | mean return | 95 % CI | wall time [s] |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for arm in ARMS:
        ok = [r for r in rows if r["arm"] == arm and "error" not in r]
        if not ok:
            continue
        mean, half = mean_ci95([r["mean_return"] for r in ok])
        wall = sum(r["wall_s"] for r in ok) / len(ok)
        frames = sum(r["frames"] for r in ok) / len(ok)
        lines.append(
            f"| {arm} | {len(ok)} | {frames:.0f} | {mean:.2f} | ± {half:.2f} | {wall:.1f} |"
        )
    lines += ["", *(f"- {n}" for n in notes)] if notes else []
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Run every (arm, seed), write ``runs.csv`` and ``summary.md``; returns the rows."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=SpreadRun.frames, help="env steps per run")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--arms", nargs="+", choices=ARMS, default=list(ARMS))
    ap.add_argument("--smoke", action="store_true", help="two updates per run")
    ap.add_argument("--out", default=str(ROOT / "results" / "mpe"))
    ap.add_argument("--benchmarl-python", default=str(DEFAULT_BENCHMARL_PYTHON))
    ap.add_argument("--one", choices=ARMS, help=argparse.SUPPRESS)  # a child run
    ap.add_argument("--run", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        import torch

        torch.set_num_threads(1)
        settings = json.loads(args.run)
        settings["hidden"] = tuple(settings["hidden"])  # JSON has lists only
        result = RUNNERS[args.one](SpreadRun(**settings))
        print("RESULT " + json.dumps(result), flush=True)
        return [result]

    from sagin.atomic import write_text_atomic

    base = SMOKE if args.smoke else SpreadRun(frames=args.frames)
    rows: list[dict[str, Any]] = []
    notes: list[str] = []
    for arm in args.arms:
        python = sys.executable
        if arm == "benchmarl-mappo":
            python = args.benchmarl_python
            if not Path(python).exists():
                notes.append(
                    f"{arm}: not run, no BenchMARL interpreter at {python} (make "
                    ".venv-benchmarl/.installed, then pip install -e '.[mpe]' there)"
                )
                continue
        for seed in args.seeds:
            row = run_in_subprocess(arm, replace(base, seed=seed), python)
            print(json.dumps(row), flush=True)
            rows.append(row)
            if "error" in row:
                notes.append(f"{arm} seed {seed} failed: {row['error']}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fields = ["arm", "seed", "frames", "mean_return", "wall_s", "error"]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(out / "runs.csv", buf.getvalue())
    write_text_atomic(out / "summary.md", summarize(rows, base, notes))
    print(summarize(rows, base, notes))
    return rows


if __name__ == "__main__":
    main()

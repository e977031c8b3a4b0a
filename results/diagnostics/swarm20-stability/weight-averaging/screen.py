"""Checkpoints against weight averages of late checkpoints, on the validation missions.

python results/diagnostics/swarm20-stability/weight-averaging/screen.py RUN

``RUN`` is a ``train.py`` run folder trained with ``--checkpoint-every 30``; writes
``RUN/swa_screen_all.json`` (``plain``: mission -> SEE of the checkpoint; ``avg``: first
mission past which the checkpoints are averaged -> SEE of the average).
"""

import io
import json
import re
import sys
import zipfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[4]))

import torch as th

from policies.factory import load_variant_model
from sagin.env.missions import model_policy, resolve_run, run_missions, validation_seeds
from sagin.env.swarm import SwarmEnv
from sagin.variants import get_variant

AGENT_STEPS_PER_MISSION = 800  # 20 UAVs x 40 slots


def main(run_dir: Path) -> None:
    run = resolve_run(str(run_dir / "final_model.zip"))
    variant = get_variant(run.variant)
    model = load_variant_model(run.variant, run.model_path, run.config, device="cpu")
    env = SwarmEnv(run.config, variant.env_options(run.config, true_metrics=True))
    seeds = validation_seeds(0, run.config.train.episodes, 10)
    states = {}
    for path in run_dir.glob("checkpoints/model_*_steps.zip"):
        mission = int(re.findall(r"\d+", path.name)[-1]) // AGENT_STEPS_PER_MISSION
        raw = zipfile.ZipFile(path).read("policy.pth")
        states[mission] = th.load(io.BytesIO(raw), weights_only=True)

    def score(state: dict) -> float:
        model.policy.load_state_dict(state)
        return float(run_missions(env, model_policy(model), seeds).mean_ci[0])

    def average(missions: list[int]) -> dict:
        first, last = states[missions[0]], states[missions[-1]]
        return {
            k: sum(states[m][k].double() for m in missions).div(len(missions)).to(t.dtype)
            if t.is_floating_point()
            else last[k]
            for k, t in first.items()
        }

    last = max(states)
    result: dict[str, dict[int, float]] = {"plain": {}, "avg": {}}
    for m in sorted(states):
        if m >= 1500 and (m % 90 == 0 or m == last):
            result["plain"][m] = score(states[m])
            print("checkpoint", m, round(result["plain"][m]), flush=True)
    for start in (1500, 2100, 2400, 2700):
        window = [m for m in sorted(states) if m > start]
        result["avg"][start] = score(average(window))
        print("average past", start, len(window), round(result["avg"][start]), flush=True)
    (run_dir / "swa_screen_all.json").write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main(Path(sys.argv[1]))

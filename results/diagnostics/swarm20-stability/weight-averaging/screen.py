"""Offline screen: plain checkpoints vs. weight averages over late checkpoints, on validation."""
import sys, re, json, zipfile, io, pathlib
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[4]))
import torch as th
from policies.factory import load_variant_model
from sagin.env.missions import resolve_run, run_missions, model_policy, validation_seeds
from sagin.env.swarm import SwarmEnv
from sagin.variants import get_variant

run_dir = pathlib.Path(sys.argv[1]); spm = 800
run = resolve_run(str(run_dir / 'final_model.zip'))
variant = get_variant(run.variant)
model = load_variant_model(run.variant, run.model_path, run.config, device='cpu')
env = SwarmEnv(run.config, variant.env_options(run.config, true_metrics=True))
seeds = validation_seeds(0, run.config.train.episodes, 10)
ck = sorted(run_dir.glob('checkpoints/model_*_steps.zip'), key=lambda p: int(re.findall(r'\d+', p.name)[-1]))
sds = {int(re.findall(r'\d+', p.name)[-1]) // spm: th.load(io.BytesIO(zipfile.ZipFile(p).read('policy.pth')), weights_only=True) for p in ck}
def score(sd):
    model.policy.load_state_dict(sd)
    return run_missions(env, model_policy(model), seeds).mean_ci[0]
def avg(ms):
    out = {}
    for k in sds[ms[0]]:
        t = sds[ms[0]][k]
        out[k] = sum(sds[m][k].double() for m in ms).div(len(ms)).to(t.dtype) if t.is_floating_point() else sds[ms[-1]][k]
    return out
res = {'plain': {}, 'avg': {}}
last = max(sds)
only = sys.argv[2] if len(sys.argv) > 2 else 'all'
if only in ('all', 'plain'):
    for m in sorted(sds):
        if m >= 1500 and (m % 90 == 0 or m == last):
            res['plain'][m] = score(sds[m]); print('plain', m, round(res['plain'][m]), flush=True)
for start in (1500, 2100, 2400, 2700):
    ms = [m for m in sorted(sds) if m > start]
    res['avg'][start] = score(avg(ms)); print('avg from', start, len(ms), 'ckpts', round(res['avg'][start]), flush=True)
(run_dir / f'swa_screen_{only}.json').write_text(json.dumps(res, indent=1))

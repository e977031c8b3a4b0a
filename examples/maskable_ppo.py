"""A new learning method as a plugin: plain sb3-contrib MaskablePPO, one file and three
registrations, then usable by every command without editing the package.

    SAGIN_PLUGINS=examples.maskable_ppo python train.py --algo maskable-ppo-csi --profile quick
    SAGIN_PLUGINS=examples.maskable_ppo python -m sagin.evaluate logs/maskable-ppo-csi__...
    SAGIN_PLUGINS=examples.maskable_ppo python -m sagin.experiments compare --profile quick \\
        --only maskable-ppo-csi,mappo-rbhr-csi

MaskablePPO sees each UAV as one sub-env of the swarm VecEnv with one shared policy, like
IPPO, but with SB3's own networks (a ``CombinedExtractor`` over ``local`` and ``global``: the
global state enters the actor too) and no value normalization. The hyperparameters are Table
III's (``config.train``); the algorithm's builder decides which of them it takes.
"""

from __future__ import annotations

from typing import Any

from sb3_contrib import MaskablePPO

from policies.factory import BuildOptions, register_algorithm
from sagin.config import Config
from sagin.env.swarm import EnvOptions
from sagin.experiments.registry import Arm, register_arm
from sagin.variants import Variant, register_variant


def build(env: Any, config: Config, opts: BuildOptions) -> MaskablePPO:
    """A fresh MaskablePPO from Table III on the swarm VecEnv."""
    tr = config.train
    return MaskablePPO(
        "MultiInputPolicy",
        env,
        learning_rate=tr.learning_rate,
        n_steps=opts.steps_per_mission * tr.episodes_per_update,
        batch_size=tr.batch_size,
        n_epochs=tr.n_epochs,
        gamma=tr.gamma,
        gae_lambda=tr.gae_lambda,
        clip_range=tr.clip_range,
        ent_coef=tr.ent_coef,
        vf_coef=tr.vf_coef,
        target_kl=tr.target_kl,
        tensorboard_log=opts.tensorboard_log,
        seed=opts.seed,
        device=opts.device,
        verbose=0,
    )


register_algorithm("maskable-ppo", MaskablePPO, build)
register_variant(Variant("maskable-ppo-csi", "maskable-ppo", EnvOptions(csi="perfect")))
register_arm("compare", Arm("maskable-ppo-csi", "maskable-ppo-csi", "learned"))

"""Baselines of Sec. V-B that are not SB3 algorithms: the AO optimizers (:mod:`sagin.baselines.ao`).

MADDPG-CSI, a learned baseline, lives with the other algorithms in :mod:`policies`.
"""

#!/bin/bash
# Probe: what knowing the changed world exactly is worth to the shipped paper-profile
# MAPPO-RBHR-CKM model (results/paper/mappo-rbhr-ckm__s0), against its aged map, the map
# measured again and the online refresh, in the world of blockers.sh (8 new blockers);
# 6 development missions (20000-20005), N_ff = 16. ckm.perfect=true: the map without error
# (its queries read the true channel of the world in force, no acquisition).
cd "$(git rev-parse --show-toplevel)"

PY=${PY:-python}
OUT=${OUT:-logs/probe}
M=results/paper/mappo-rbhr-ckm__s0
E="--episodes 6 --seed 20000 --no-plots --set scenario.channel.num_realizations=16"
B="--set scenario.world_change.new_blockers=8"
R="--set ckm.refresh.samples_per_slot=2 --set ckm.refresh.change_threshold=3 --set ckm.refresh.prior_weight=0.1"
$PY -m sagin.evaluate $M $E --set ckm.perfect=true --out $OUT/perfect-ckm-0
$PY -m sagin.evaluate $M $E $B --set ckm.perfect=true --out $OUT/perfect-ckm-blocked
# the refresh's options: any A2G link measured (not only the serving one), where that BS has
# measured least (coverage), the nearest residual instead of the kernel average
$PY -m sagin.evaluate $M $E $B $R --set ckm.refresh.links=any --out $OUT/perfect-refresh-any
$PY -m sagin.evaluate $M $E $B $R --set ckm.refresh.links=any --set ckm.refresh.selection=coverage --out $OUT/perfect-refresh-any-coverage
# (flown with $R's prior_weight=0.1, which the nearest estimator never read: it is refused
# with it since, and the SEE is the same without it)
RN="--set ckm.refresh.samples_per_slot=2 --set ckm.refresh.change_threshold=3"
$PY -m sagin.evaluate $M $E $B $RN --set ckm.refresh.estimator=nearest --out $OUT/perfect-refresh-nearest
# a measurement oracle: every A2G link of every UAV every slot (40 x 2 a slot), the nearest
# residual within 12 m: the map right along the flown paths
$PY -m sagin.evaluate $M $E $B --set ckm.refresh.samples_per_slot=40 --set ckm.refresh.links=any --set ckm.refresh.change_threshold=3 --set ckm.refresh.estimator=nearest --set ckm.refresh.bandwidth_m=12 --out $OUT/perfect-refresh-oracle
echo PROBE DONE
# the largest change of sweep-map-age in another world: 32 blockers at world_change.seed 1
B32="--set scenario.world_change.new_blockers=32 --set scenario.world_change.seed=1"
$PY -m sagin.evaluate $M $E $B32 --out $OUT/perfect-b32w1-aged
$PY -m sagin.evaluate $M $E $B32 --set ckm.perfect=true --out $OUT/perfect-b32w1-perfect
$PY -m sagin.evaluate $M $E $B32 --set scenario.world_change.remap=true --out $OUT/perfect-b32w1-remap
$PY -m sagin.evaluate $M $E $B32 $R --out $OUT/perfect-b32w1-refresh
echo PROBE B32 DONE

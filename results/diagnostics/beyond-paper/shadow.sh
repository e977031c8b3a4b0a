#!/bin/bash
# Probe: the shadow estimator of the online refresh (ckm.refresh.estimator=shadow: a direct
# path measured 6 dB or more below the map's darkens its station's ray beyond it, a clear one
# clears the ray before it) against the aged map, the map without error and the map measured
# again, with the shipped paper-profile MAPPO-RBHR-CKM model (results/paper/mappo-rbhr-ckm__s0),
# 6 development missions (20000-20005), N_ff = 16, 2 measurements per slot (80 per mission),
# at 8 new blockers (world 0) and at sweep-map-age's largest change, 32 blockers (world 1).
# The references are perfect_map.sh's and blockers.sh's folders; the nearest estimator at 32
# blockers (perfect-b32w1-nearest) was flown with prior_weight=0.1, which it never read.
cd "$(git rev-parse --show-toplevel)"

PY=${PY:-python}
OUT=${OUT:-logs/probe}
M=results/paper/mappo-rbhr-ckm__s0
E="--episodes 6 --seed 20000 --no-plots --set scenario.channel.num_realizations=16"
B8="--set scenario.world_change.new_blockers=8"
B32="--set scenario.world_change.new_blockers=32 --set scenario.world_change.seed=1"
S="--set ckm.refresh.samples_per_slot=2 --set ckm.refresh.estimator=shadow"
$PY -m sagin.evaluate $M $E $B32 --set ckm.refresh.samples_per_slot=2 --set ckm.refresh.change_threshold=3 --set ckm.refresh.estimator=nearest --out $OUT/perfect-b32w1-nearest
for B in B32 B8; do
  tag=$([ $B = B32 ] && echo b32w1 || echo b8)
  $PY -m sagin.evaluate $M $E ${!B} $S --out $OUT/shadow-$tag-p1
  $PY -m sagin.evaluate $M $E ${!B} $S --set ckm.refresh.prior_weight=0.1 --out $OUT/shadow-$tag-p0.1
  $PY -m sagin.evaluate $M $E ${!B} $S --set ckm.refresh.links=any --out $OUT/shadow-$tag-p1-any
done
echo SHADOW DONE

#!/bin/bash
# Probe: the shipped paper-profile MAPPO-RBHR-CKM model (results/paper/mappo-rbhr-ckm__s0) in
# a world where 8 buildings were put up after the map was measured
# (scenario.world_change.new_blockers=8), and the online refresh settings tried there;
# 6 development missions (20000-20005), N_ff = 16. AO-Joint-CSI sees the new world.
cd "$(git rev-parse --show-toplevel)"

PY=${PY:-python}
OUT=${OUT:-logs/probe}
M=results/paper/mappo-rbhr-ckm__s0
E="--episodes 6 --seed 20000 --no-plots --set scenario.channel.num_realizations=16"
B="--set scenario.world_change.new_blockers=8"
R="--set ckm.refresh.samples_per_slot=2"
$PY -m sagin.evaluate $M $E --out $OUT/blockers-ckm-0
$PY -m sagin.evaluate $M $E $B --out $OUT/blockers-ckm-aged
$PY -m sagin.evaluate $M $E $B --set scenario.world_change.remap=true --out $OUT/blockers-ckm-remap
$PY -m sagin.evaluate $M $E $B $R --out $OUT/blockers-ckm-refresh
$PY -m sagin.evaluate $M $E $B $R --set ckm.refresh.selection=surprise --out $OUT/blockers-ckm-refresh-surprise
$PY -m sagin.evaluate $M $E $B $R --set ckm.refresh.change_threshold=3 --out $OUT/blockers-ckm-refresh-t3
$PY -m sagin.evaluate $M $E $B $R --set ckm.refresh.change_threshold=3 --set ckm.refresh.selection=surprise --out $OUT/blockers-ckm-refresh-t3-surprise
$PY -m sagin.evaluate $M $E $B $R --set ckm.refresh.change_threshold=3 --set ckm.refresh.prior_weight=0.1 --out $OUT/blockers-ckm-refresh-t3-p0.1
$PY -m sagin.evaluate $M $E $B $R --set ckm.refresh.change_threshold=3 --set ckm.refresh.prior_weight=0.1 --set ckm.refresh.bandwidth_m=40 --out $OUT/blockers-ckm-refresh-t3-p0.1-h40
AO="$PY -m sagin.baselines.ao ao-joint-csi --profile paper --seed 0 --episodes 6 --eval-seed 20000 --no-plots --set scenario.channel.num_realizations=16"
$AO --out $OUT/blockers-ao-0
$AO $B --out $OUT/blockers-ao-8
echo PROBE DONE

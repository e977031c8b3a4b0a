#!/bin/bash
# Probe: the shipped paper-profile MAPPO-RBHR-CKM model (results/paper/mappo-rbhr-ckm__s0,
# trained on the whole swarm) flown with k UAVs that take off late and k that land early per
# mission (scenario.mission.late_joiners / early_leavers); AO-Joint-CSI at each k; 5 dev
# missions, N_ff = 16. Level 0 is size-ckm-20 and ao-0 (size.sh, map_age.sh).
cd "$(git rev-parse --show-toplevel)"

PY=${PY:-python}
M=results/paper/mappo-rbhr-ckm__s0
NFF="--set scenario.channel.num_realizations=16"
for k in 2 4 8; do
  S="--set scenario.mission.late_joiners=$k --set scenario.mission.early_leavers=$k"
  $PY -m sagin.evaluate $M --episodes 5 --seed 20000 --no-plots $NFF $S --out ${OUT:-logs/probe}/churn-ckm-$k
  $PY -m sagin.baselines.ao ao-joint-csi --profile paper --seed 0 --episodes 5 --eval-seed 20000 --no-plots --out ${OUT:-logs/probe}/churn-ao-$k $NFF $S
done
echo PROBE DONE

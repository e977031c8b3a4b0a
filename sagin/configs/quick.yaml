# A small instance for tests, laptops and the quick experiment profile: fewer UAVs and
# fast-fading realizations, short training. Everything not listed takes the paper's value.
# The training values below depart from Table III for this scale; each is measured in
# docs/MODEL.md ("Why from-scratch MAPPO lost to AO") and docs/RESULTS.md.
scenario:
  uav:
    count: 5
  channel:
    num_realizations: 16
train:
  episodes: 3000              # 600: AO-Joint +1.8 %; with the rank feature 3000 give +4.6 % (3 seeds)
  episodes_per_update: 4      # 4 x 5 UAVs x 40 slots = 800 samples, as one 20-UAV mission
  learning_rate: 1.0e-3       # 1e-4 learns too slowly in 600 missions
  learning_rate_final: 0.0    # annealed linearly: the final model ends near the best one
  reward_beta: 0.0            # team reward: beta = 0.5 collapses 5 UAVs onto the ABS
  rank_feature: true          # each UAV's rank by map gain per BS: unseen layouts -10.6 % -> +3.7 %
  num_seeds: 3
maddpg:
  rank_feature: false         # MADDPG keeps its measured observation: 1.55x random -> 1.19x with it

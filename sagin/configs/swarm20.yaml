# The paper's swarm at a budget that fits 2 cores: 20 UAVs and the paper's
# capacities 8/8/8/8 (its load ratio: 20 UAVs over 32 slots, 8 on the GBS), with 16 fast-fading
# realizations instead of 100 and 3000 training missions instead of 10 000 (about 20 min per
# run, two at a time on 2 cores). Everything not listed takes the paper's value (Tables I-III),
# the reward weight beta = 0.5 included; the learning-rate schedule is the quick profile's
# (docs/MODEL.md). The committed runs in results/compare/swarm20/ were trained with 1000
# missions (their config.yaml says so); results/compare/swarm20-e3000/ holds the 3000-mission
# runs.
scenario:
  channel:
    num_realizations: 16
train:
  episodes: 3000
  episodes_per_update: 2      # 1600 samples per update: at one mission every update stopped at the KL target
  learning_rate: 1.0e-3
  learning_rate_final: 0.0
  num_seeds: 3

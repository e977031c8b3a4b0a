# A small instance for tests, laptops and the quick experiment profile: fewer UAVs and
# fast-fading realizations, short training. Everything not listed takes the paper's value.
scenario:
  uav:
    count: 5
  channel:
    num_realizations: 16
train:
  episodes: 200
  num_seeds: 3

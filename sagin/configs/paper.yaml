# The paper's profile: Tables I-III and Sec. V-A. Values the paper leaves open are marked
# "(open)" and explained in docs/MODEL.md.
scenario:
  seed: 0                        # static world (scatterers); (open)
  area:
    x_min_m: 0.0
    x_max_m: 500.0               # 500 m x 500 m (Sec. V-A)
    y_min_m: 0.0
    y_max_m: 500.0
    latitude_deg: 32.06          # (open) Nanjing, the authors' city
    longitude_deg: 118.79
    altitude_m: 0.0
  gbs:
    position_m: [250.0, 250.0, 25.0]   # height 25 m (Table I); x, y (open)
    carrier_hz: 6.7e9
    tx_power_dbm: 46.0
    array_shape: [4, 4]
    spacing_wavelengths: 0.5
    boresight_azimuth_deg: 45.0        # (open)
    tilt_deg: -10.0                    # downtilted (Table I); angle (open)
    capacity: 8
  abs:
    position_m: [100.0, 400.0, 25.0]   # height 25 m (Table I); x, y (open)
    carrier_hz: 4.7e9
    tx_power_dbm: 46.0
    array_shape: [4, 4]
    spacing_wavelengths: 0.5
    boresight_azimuth_deg: -45.0       # (open)
    tilt_deg: 30.0                     # uptilted (Table I); angle (open)
    capacity: 8
  leo:
    count: 2
    altitude_m: 550.0e3
    inclination_deg: 53.0              # (open)
    pass_offsets_deg: [0.0, -5.2]      # (open) one overhead, one rising from ~40 deg
    carrier_hz: 2.185e9
    tx_power_dbm: 64.0                 # 34 dBW
    array_shape: [8, 8]
    spacing_wavelengths: 0.5
    capacity: 8
    tle_file: null
    min_elevation_deg: 10.0            # (open)
  eve:
    position_m: [300.0, 300.0, 1.5]    # (open)
    noise_figure_db: 7.0               # (open)
  uav:
    count: 20
    altitude_m: 100.0
    speed_mps: 20.0
    bandwidth_hz: 1.0e6
    min_separation_m: 3.0
    noise_figure_db: 7.0               # (open)
    ula_elements: 64                   # K, as in Sec. II-B2
    ula_spacing_wavelengths: 0.5
    communication_range_m: 100.0       # (open)
    edge_margin_m: 25.0                # (open)
    propulsion:
      blade_profile_power_w: 79.86
      induced_power_w: 88.63
      tip_speed_mps: 120.0
      induced_velocity_mps: 4.03
      fuselage_drag_ratio: 0.6
      air_density_kgpm3: 1.225
      rotor_solidity: 0.05
      rotor_disk_area_m2: 0.503
  ma:
    nominal_shape: [2, 2]              # M = 4, the 2x2 array of Sec. V-A
    nominal_spacing_wavelengths: 0.5
    min_spacing_wavelengths: 0.5
    region_half_width_wavelengths: 4.0
    num_shifts: 9
    max_shift_wavelengths: 3.75        # (open)
    grid_points_per_axis: 7            # 49-point per-antenna grid
    reference: longest_a2g             # (open)
  channel:
    los_a: 9.61
    los_b: 0.16
    eta_los_db: 1.0
    eta_nlos_db: 20.0
    num_paths: 3
    scatterer_height_m: [5.0, 30.0]    # (open)
    rician_k_db: 10.0                  # (open)
    num_realizations: 100
    noise_psd_dbm_hz: -174.0
  link:
    combining: mmse
    rzf_regularization: mmse
    leo_interference: false            # (open) the paper's SINR; true: the other satellite as interference
  mission:
    num_slots: 40
    slot_s: 1.0                        # (open)
    num_headings: 8                    # (open)
    epoch_utc: "2026-03-20T04:00:00"   # (open)
    collision_check: instant           # d_min at the slot instants (eq. mobility_collision); segment: also between them (MODEL.md)
ckm:
  layout: grid
  spacing_m: 12.5                      # (open) 41 x 41 = 1681 measurement points
  num_random_points: 1681
  gain_noise_db: 0.5                   # (open)
  fraction_noise: 0.01                 # (open)
  length_noise_m: 1.0e-3               # (open)
  direction_noise: 1.0e-3              # (open)
  variogram_model: gaussian            # (open)
  n_closest_points: 49
  map_spacing_m: 5.0
  cache_dir: logs/ckm
  seed: 0
train:
  actor_hidden: [128, 128]
  critic_hidden: [256, 256, 256]
  activation: tanh
  learning_rate: 1.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  clip_range_vf: 0.2
  n_epochs: 10
  batch_size: 256
  ent_coef: 0.01
  vf_coef: 0.5
  target_kl: 0.015
  reward_beta: 0.5
  value_normalization: true            # (open)
  episodes: 10000
  episodes_per_update: 1
  num_seeds: 10
ao:
  iterations: 3                        # (open) I_ao
  restarts: 2                          # (open) R
  tolerance: 1.0e-6
  seed: 0
maddpg:                                # (open) the paper gives no MADDPG hyperparameters
  actor_hidden: [128, 128]
  critic_hidden: [256, 256, 256]
  actor_learning_rate: 1.0e-4
  critic_learning_rate: 1.0e-3
  gamma: 0.99
  tau: 0.01
  buffer_size: 100000
  batch_size: 256
  learning_starts: 400
  train_freq: 1
  train_freq_unit: mission              # one update per episode: the paper's O(E B_batch U (C_actor + C_Q)); "slot": DDPG's, 40 per mission
  gradient_steps: 1
  gumbel_temperature: 1.0
  max_grad_norm: 0.5

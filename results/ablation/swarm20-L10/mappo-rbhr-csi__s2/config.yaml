scenario:
  area:
    x_min_m: 0.0
    x_max_m: 500.0
    y_min_m: 0.0
    y_max_m: 500.0
    latitude_deg: 32.06
    longitude_deg: 118.79
    altitude_m: 0.0
  gbs:
    position_m:
    - 250.0
    - 250.0
    - 25.0
    carrier_hz: 6700000000.0
    tx_power_dbm: 46.0
    array_shape:
    - 4
    - 4
    spacing_wavelengths: 0.5
    boresight_azimuth_deg: 45.0
    tilt_deg: -10.0
    capacity: 8
  abs:
    position_m:
    - 100.0
    - 400.0
    - 25.0
    carrier_hz: 4700000000.0
    tx_power_dbm: 46.0
    array_shape:
    - 4
    - 4
    spacing_wavelengths: 0.5
    boresight_azimuth_deg: -45.0
    tilt_deg: 30.0
    capacity: 8
  leo:
    count: 2
    altitude_m: 550000.0
    inclination_deg: 53.0
    pass_offsets_deg:
    - 0.0
    - -5.2
    carrier_hz: 2185000000.0
    tx_power_dbm: 64.0
    array_shape:
    - 8
    - 8
    spacing_wavelengths: 0.5
    capacity: 8
    tle_file: null
    min_elevation_deg: 10.0
  eve:
    position_m:
    - 300.0
    - 300.0
    - 1.5
    noise_figure_db: 7.0
  extra_gbs: []
  extra_abs: []
  extra_eves: []
  uav:
    count: 20
    altitude_m: 100.0
    speed_mps: 20.0
    bandwidth_hz: 1000000.0
    min_separation_m: 3.0
    noise_figure_db: 7.0
    ula_elements: 64
    ula_spacing_wavelengths: 0.5
    communication_range_m: 100.0
    edge_margin_m: 25.0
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
    nominal_shape:
    - 2
    - 2
    nominal_spacing_wavelengths: 0.5
    min_spacing_wavelengths: 0.5
    region_half_width_wavelengths: 4.0
    num_shifts: 9
    max_shift_wavelengths: 3.75
    grid_points_per_axis: 7
    reference: longest_a2g
  channel:
    los_a: 9.61
    los_b: 0.16
    eta_los_db: 1.0
    eta_nlos_db: 20.0
    num_paths: 10
    scatterer_height_m:
    - 5.0
    - 30.0
    rician_k_db: 10.0
    num_realizations: 16
    noise_psd_dbm_hz: -174.0
    model: paper
  world_change:
    moved_fraction: 0.0
    displacement_m: 0.0
    remap: false
    seed: 0
    new_blockers: 0
    blocker_radius_m: 25.0
    blocker_height_m: 60.0
    blockage_loss_db: 20.0
  link:
    combining: mmse
    rzf_regularization: mmse
    leo_interference: false
  mission:
    num_slots: 40
    slot_s: 1.0
    num_headings: 8
    epoch_utc: '2026-03-20T04:00:00'
    layout: fixed
    eve: fixed
    collision_check: instant
    late_joiners: 0
    early_leavers: 0
  seed: 0
ckm:
  layout: grid
  spacing_m: 12.5
  num_random_points: 1681
  gain_noise_db: 0.5
  fraction_noise: 0.01
  length_noise_m: 0.001
  direction_noise: 0.001
  variogram_model: gaussian
  n_closest_points: 49
  map_spacing_m: 5.0
  cache_dir: logs/ckm
  seed: 0
  refresh:
    samples_per_slot: 0
    bandwidth_m: 25.0
    prior_weight: 1.0
    memory: 2000
    seed: 0
    change_threshold: 0.0
    selection: random
    estimator: kernel
    shadow_threshold_db: 6.0
    links: serving
  perfect: false
train:
  actor_hidden:
  - 128
  - 128
  critic_hidden:
  - 256
  - 256
  - 256
  activation: tanh
  learning_rate: 0.001
  learning_rate_final: 0.0
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  clip_range_vf: 0.2
  n_epochs: 10
  batch_size: 256
  ent_coef: 0.01
  ent_coef_final: null
  vf_coef: 0.5
  target_kl: 0.015
  reward_beta: 0.5
  value_normalization: true
  episodes: 3000
  episodes_per_update: 2
  credit: hybrid
  lookahead: false
  myopic_heads: false
  team_heads: false
  eve_feature: false
  rank_feature: false
  actor_input: local
  link_head: linear
  reward_position: next
  bc_missions: 50
  bc_epochs: 50
  bc_learning_rate: 0.001
  average_from: null
  average_every: 30
  num_seeds: 3
ao:
  iterations: 3
  restarts: 2
  tolerance: 1.0e-06
  seed: 0
  objective: slot
maddpg:
  actor_hidden:
  - 128
  - 128
  critic_hidden:
  - 256
  - 256
  - 256
  actor_learning_rate: 0.0001
  critic_learning_rate: 0.001
  gamma: 0.99
  tau: 0.01
  buffer_size: 100000
  batch_size: 256
  learning_starts: 400
  train_freq: 1
  train_freq_unit: mission
  gradient_steps: 1
  gumbel_temperature: 1.0
  max_grad_norm: 0.5
  rank_feature: null

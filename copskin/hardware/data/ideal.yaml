# The emulated world with every gap closed (WorldConfig.ideal()): the simulator's cop_to_taxels
# response, a nominal noiseless skin, the trial's own actuators, no delays. Through it the
# deployment stack sees what the simulator shows, minus its Table 7 observation noise and delays.
format: copskin.world/1
name: ideal
seed: 0
skin:
  response: mapping
  normal_only: true
  elastic_depth_per_pitch: 1.25
  elastic_contact_radius: 0.0015
  elastic_quad: 2
  rotation_deg: 0.0
  gain_spread: 0.0
  offset_spread: 0.0
  idle_z_counts: 0.0
  noise_counts: 0.0
  dead_fraction: 0.0
  temp_start_k: 303.0
  temp_rise_k: 0.0
  temp_tau_s: 60.0
  temp_coeff_counts_per_k: 0.0
stream:
  rate_hz: 100.0
  jitter_s: 0.0
  delay_s: 0.0
actuators:
  base: trial
  kp_scale: 1.0
  kv_scale: 1.0
  damping_scale: 1.0
  frictionloss_scale: 1.0
  command_delay_s: 0.0
joints:
  delay_s: 0.0
  noise_rad: 0.0

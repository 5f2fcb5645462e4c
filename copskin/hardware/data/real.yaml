format: copskin.world/1
name: real
seed: 0
skin:
  response: elastic
  normal_only: false
  elastic_depth_per_pitch: 1.25
  elastic_contact_radius: 0.0015
  elastic_quad: 2
  rotation_deg: 8.0
  gain_spread: 0.2
  offset_spread: 1500.0
  idle_z_counts: 3800.0
  noise_counts: 3.5
  dead_fraction: 0.01
  temp_start_k: 303.0
  temp_rise_k: 2.0
  temp_tau_s: 60.0
  temp_coeff_counts_per_k: 5.0
stream:
  rate_hz: 100.0
  jitter_s: 0.002
  delay_s: 0.02
actuators:
  base: nominal
  kp_scale: 0.85
  kv_scale: 1.3
  damping_scale: 1.5
  frictionloss_scale: 2.0
  command_delay_s: 0.01
joints:
  delay_s: 0.01
  noise_rad: 0.002

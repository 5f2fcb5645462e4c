# real.yaml without the temperature drift (docs/world.md, "Orientation calibration on the world's skin"):
# the same skin draw (seed 0: gains, offsets, rotations, dead taxels), the counts do not drift.
format: copskin.world/1
name: real_nodrift
seed: 0                         # the skin's parameters; noise seeds add the trial index
skin:
  response: elastic             # elastic-layer (Boussinesq kernel over each taxel's element), not cop_to_taxels
  normal_only: false            # the skin feels shear too (the simulator's observation keeps the normal force)
  elastic_depth_per_pitch: 1.25 # layer thickness, in taxel pitches
  elastic_contact_radius: 0.0015  # m, contact disc the load spreads over
  elastic_quad: 2               # quadrature points per element side
  rotation_deg: 8.0             # each taxel frame turned by this about a random axis
  gain_spread: 0.2              # gains 700 * U(1 +- 0.2) counts/N per taxel axis
  offset_spread: 1500.0         # offsets 32768 + U(+-1500) counts per axis ...
  idle_z_counts: 3800.0         # ... and z higher by 3800 (a real idle hand sits near 36 600)
  noise_counts: 3.5             # per axis, std (about 5 mN at 700 counts/N)
  dead_fraction: 0.01           # taxels reading 0 on every axis
  temp_start_k: 303.0           # T(t) = start + rise * (1 - exp(-t / tau))
  temp_rise_k: 2.0
  temp_tau_s: 60.0
  temp_coeff_counts_per_k: 0.0  # no temperature drift (else as real.yaml)
stream:
  rate_hz: 100.0
  jitter_s: 0.002               # each frame sent U(0, 2 ms) late
  delay_s: 0.02                 # the sensor's latency: a frame shows the skin 20 ms earlier
actuators:
  base: nominal                 # factors below apply to the nominal actuators ('trial': the sim trial's Table 7 draw)
  kp_scale: 0.85
  kv_scale: 1.3
  damping_scale: 1.5
  frictionloss_scale: 2.0
  command_delay_s: 0.01
joints:
  delay_s: 0.01
  noise_rad: 0.002

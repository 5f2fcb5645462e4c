class: BalanceConfig
num_envs: 128
obs: pos
seed: 0
nthread: 1
timestep: 0.01
substeps: 5
episode_s: 10.0
kp: 6.0
kv: 0.15
randomize: true
reward_dt: true
max_qvel: 200.0
reset_settle_s: 0.0
actuators: null
backend: batch
warp_device: ''
warp_nconmax: 0
warp_njmax: 0
action:
  scale: 0.05
  alpha: 0.5
observation:
  representation: pos
  modules:
  - index_tip
  - middle_tip
  - ring_tip
  - thumb_tip
  normal_only: true
  noise:
    enabled: true
    joint: 0.1
    force_prob: 0.2
    force_rotation: 0.1
    force_scale:
    - 0.9
    - 1.1
    point_prob: 0.2
    point: 0.001
  joint_delay: 0.05
  contact_delay:
  - 0.05
  - 0.1
  taxel_mask: 0.0
randomization:
  kp_scale:
  - 0.8
  - 1.2
  kv_scale:
  - 0.7
  - 1.3
  ball_mass:
  - 0.05
  - 0.25
  ball_friction:
  - 0.0
  - 0.01
  ball_offset: 0.05
  ball_offset_scale: 0.3
  plate_mass:
  - 0.035
  - 0.055
  plate_friction:
  - 0.0
  - 0.01
  plate_offset: 0.005
  hand_friction:
  - 1.8
  - 1.9
  hand_tilt: 0.02
  joint_offset: 0.05
rewards:
  goal_distance:
    weight: 1.0
    scale: 0.05
  plate_contact:
    weight: 0.2
    scale: 0.0
  ball_plate_velocity:
    weight: -1.0
    scale: 0.3
  plate_position:
    weight: -1.0
    scale: 0.15
  plate_yaw:
    weight: -1.0
    scale: 0.5
  ball_fallen:
    weight: -200.0
    scale: null
  action_diff:
    weight: -1.0
    scale: 16.0
eval_cap_s: 20.0
ball: train
plate_half: 0.06
plate_half_thickness: 0.0025
hand_tilt_bias:
- 0.0
- 0.0
joint_offset_targets: false
taxel_sites: false
collide: tips

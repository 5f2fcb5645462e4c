class: InsertionConfig
num_envs: 128
obs: mag
seed: 0
nthread: 1
timestep: 0.005
substeps: 10
episode_s: 10.0
kp: 3.0
kv: 0.1
randomize: true
reward_dt: false
max_qvel: 200.0
reset_settle_s: 0.2
actuators: null
backend: batch
warp_device: ''
warp_nconmax: 128
warp_njmax: 256
action:
  scale: 0.03
  alpha: 0.5
observation:
  representation: mag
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
  round_trip: false
  cop_method: paper
  cop_normal: estimate
randomization:
  kp_scale:
  - 0.8
  - 1.2
  kv_scale:
  - 0.7
  - 1.3
  peg_mass:
  - 0.03
  - 0.04
  peg_friction_static:
  - 0.2
  - 0.4
  peg_friction:
  - 0.1
  - 0.2
  peg_tilt: 0.2
  peg_yaw:
  - -3.141592653589793
  - 3.141592653589793
  hole_friction_static:
  - 0.3
  - 0.5
  hole_friction:
  - 0.1
  - 0.3
  hand_friction_static:
  - 0.5
  - 0.7
  hand_friction:
  - 0.3
  - 0.5
  hand_pos: 0.005
  hand_tilt: 0.02
  hand_dof: 0.05
rewards:
  goal_distance:
    weight: 1.0
    scale: 0.015
  goal_reached:
    weight: 400.0
    scale: null
  good_contact:
    weight: 0.25
    scale: 1.0
  rotation_deviation:
    weight: -1.0
    scale: 0.6
  hand_pose_deviation:
    weight: -1.0
    scale: 0.2
  yaw_alignment:
    weight: 0.0
    scale: 0.2
  lost_grasp:
    weight: 0.0
    scale: null
eval_cap_s: 30.0
shape: all
init: nominal
ood_shift: 0.01
goal_eps: 0.003
goal_in_bore: false
terminate_on_success: true
hold_modules: 2
goal_needs_hold: true
release_s: 0.25
drop_distance: 0.05
drop_tilt: 1.0
grasp_file: ''
hand_lift: false
taxel_sites: false
chamfer: 0.008
lead_in: 0.008
collide: grasp

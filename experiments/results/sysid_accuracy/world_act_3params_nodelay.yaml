schema: copskin.actuators/1
gains:
  kp: 3.0
  kv: 0.1
timestep: 0.005
joints:
- index_0
- index_1
- index_2
- index_3
parameters:
- kp
- kv
- frictionloss
joint_names:
- index_0
- index_1
- index_2
- index_3
- middle_0
- middle_1
- middle_2
- middle_3
- ring_0
- ring_1
- ring_2
- ring_3
- thumb_0
- thumb_1
- thumb_2
- thumb_3
dynamics:
  kp:
  - 3.0
  - 3.0
  - 3.0
  - 3.0
  - 3.0
  - 3.0
  - 3.0
  - 3.0
  - 3.0
  - 3.0
  - 3.0
  - 3.0
  - 3.0
  - 3.0
  - 3.0
  - 3.0
  kv:
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  torque_limit:
  - 0.31
  - 0.56
  - 0.38
  - 0.24
  - 0.31
  - 0.56
  - 0.38
  - 0.24
  - 0.31
  - 0.56
  - 0.38
  - 0.24
  - 0.44
  - 0.34
  - 0.23
  - 0.23
  damping:
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  - 0.1
  armature:
  - 0.001
  - 0.001
  - 0.001
  - 0.001
  - 0.001
  - 0.001
  - 0.001
  - 0.001
  - 0.001
  - 0.001
  - 0.001
  - 0.001
  - 0.001
  - 0.001
  - 0.001
  - 0.001
  frictionloss:
  - 0.01
  - 0.01
  - 0.01
  - 0.01
  - 0.01
  - 0.01
  - 0.01
  - 0.01
  - 0.01
  - 0.01
  - 0.01
  - 0.01
  - 0.01
  - 0.01
  - 0.01
  - 0.01
fit:
  status: rejected
  rejected:
  - 'the RMS residual (10.700 mrad) is 5.3x the recording''s measurement noise (2.003
    mrad), above the accepted 1.5x: the model does not explain the motion (an unmodelled
    command delay? try --fit-delay), so the parameters would absorb model error'
  fitted:
    kp:
    - 0.9650926079635123
    - 2.4593897986243767
    - 2.3348026940271613
    - 4.7693151801861955
    kv:
    - 0.043641335212625025
    - 0.2348247559218826
    - 0.24680200724016838
    - 0.3169886148687596
    frictionloss:
    - 0.0011742974244893154
    - 0.014975781950932843
    - 0.01404566899398743
    - 0.10744336455960905
  accept_ratio: 1.5
  method: lsq
  rms_before_mrad: 32.22252234771032
  rms_after_mrad: 10.699811943534295
  rollouts: 272
  seconds: 102.61710584099637
  recording: /tmp/world_sysid_index/rec.h5
  noise_mrad: 2.0033212127587543
  warnings:
  - 'the RMS residual after the fit (10.700 mrad) is 5.3x the recording''s measurement
    noise (2.003 mrad, from the third differences of q): the model does not explain
    the motion (an unmodelled command delay? try --command-delay), so the parameters
    absorb model error'
  command_delay_s: 0.0
  delay_scan: null
  std_pct:
    kp:
    - 0.26665776912766254
    - 0.06920573839727615
    - 0.1788789575504618
    - 0.007874454291015655
    kv:
    - 0.8881103547192656
    - 0.12946109947428294
    - 0.2712558159165508
    - 0.24829776274343998
    frictionloss:
    - 4.65665379093246
    - 1.1268161442956863
    - 1.3264469938284489
    - 0.043551388673715004
  config:
    method: lsq
    parameters:
    - kp
    - kv
    - frictionloss
    joints: null
    mode: all
    sweeps: 1
    budget: null
    seed: 0
    threads: 2
    replay: continuous
    samples: all
    command_delay: 0.0
    bounds: null
    hand_config: null

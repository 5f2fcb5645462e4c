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
- damping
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
  - 2.5462767612577273
  - 2.5484830185179943
  - 2.555126829418146
  - 2.5274873631806702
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
  - 0.1297291195778306
  - 0.13044795709935178
  - 0.1302997104367551
  - 0.1266572434808859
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
  - 0.15011838854366882
  - 0.14956764295094518
  - 0.14982806788919564
  - 0.1500358295927095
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
  - 0.019689187958165776
  - 0.019878870244700895
  - 0.02031712682079059
  - 0.020027637432879206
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
  status: accepted
  accept_ratio: 1.5
  method: lsq
  rms_before_mrad: 23.143501458889276
  rms_after_mrad: 2.0036410951181045
  rollouts: 233
  seconds: 80.62728901599621
  recording: /tmp/world_sysid_index/rec.h5
  noise_mrad: 2.0033212127587543
  warnings: []
  command_delay_s: 0.02
  delay_scan: null
  std_pct:
    kp:
    - 0.1305933994230469
    - 0.07134793879141352
    - 0.1966516871207947
    - 1.310721792763968
    kv:
    - 0.11173896241237176
    - 0.26835075843798023
    - 0.4367166478759692
    - 2.9342319078357066
    damping:
    - 0.10708050348707987
    - 0.13822173824002826
    - 0.0840746710871272
    - 0.19424253183579182
    frictionloss:
    - 1.224094034262413
    - 0.8803513977710514
    - 0.9973341818869333
    - 2.1761645741958393
  config:
    method: lsq
    parameters:
    - kp
    - kv
    - damping
    - frictionloss
    joints: null
    mode: all
    sweeps: 1
    budget: null
    seed: 0
    threads: 2
    replay: continuous
    samples: all
    command_delay: 0.02
    bounds: null
    hand_config: null

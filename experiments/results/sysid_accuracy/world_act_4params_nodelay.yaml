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
  - 'the RMS residual (8.356 mrad) is 4.2x the recording''s measurement noise (2.003
    mrad), above the accepted 1.5x: the model does not explain the motion (an unmodelled
    command delay? try --fit-delay), so the parameters would absorb model error'
  fitted:
    kp:
    - 1.4809947533193402
    - 2.476512376403021
    - 2.3524948017822815
    - 1.4694869981353633
    kv:
    - 0.010025438353414125
    - 0.1199626671816228
    - 0.11835506929234121
    - 0.010011522121667216
    damping:
    - 0.17752437435174567
    - 0.1895304247059083
    - 0.17335599159155607
    - 0.16990844823978252
    frictionloss:
    - 0.008987941165670121
    - 0.02034629755791169
    - 0.021431260700092433
    - 0.01127898266728935
  accept_ratio: 1.5
  method: lsq
  rms_before_mrad: 32.22252234771032
  rms_after_mrad: 8.35606151723596
  rollouts: 297
  seconds: 75.11202717100241
  recording: /tmp/world_sysid_index/rec.h5
  noise_mrad: 2.0033212127587543
  warnings:
  - 'the RMS residual after the fit (8.356 mrad) is 4.2x the recording''s measurement
    noise (2.003 mrad, from the third differences of q): the model does not explain
    the motion (an unmodelled command delay? try --command-delay), so the parameters
    absorb model error'
  command_delay_s: 0.0
  delay_scan: null
  std_pct:
    kp:
    - 0.40715133510581847
    - 0.06910493992526606
    - 0.18168894558312365
    - 0.8442560027733954
    kv:
    - 7.669342725982872
    - 0.30881395002871515
    - 0.47106742444662003
    - 15.446715136801622
    damping:
    - 0.08732351243931814
    - 0.10440786876614161
    - 0.07959067780537073
    - 0.08334591836916574
    frictionloss:
    - 1.562284042395027
    - 0.933673543001671
    - 0.9405859599481468
    - 1.7280819610063058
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
    command_delay: 0.0
    bounds: null
    hand_config: null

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
  - 'the RMS residual (4.326 mrad) is 2.2x the recording''s measurement noise (2.003
    mrad), above the accepted 1.5x: the model does not explain the motion (an unmodelled
    command delay? try --fit-delay), so the parameters would absorb model error'
  fitted:
    kp:
    - 7.4641494713658885
    - 2.5574347400141177
    - 4.315128632427146
    - 7.456990799647336
    kv:
    - 0.6564406961248789
    - 0.18229243560794592
    - 0.2897721291560103
    - 0.6669911529701537
    frictionloss:
    - 0.10369121954852763
    - 0.01823143398853584
    - 0.11773950983144735
    - 0.08873411967535112
  accept_ratio: 1.5
  method: lsq
  rms_before_mrad: 21.39144261591586
  rms_after_mrad: 4.325960064566653
  rollouts: 235
  seconds: 60.161789479003346
  recording: /tmp/world_sysid_index/rec.h5
  noise_mrad: 2.0033212127587543
  warnings:
  - 'the RMS residual after the fit (4.326 mrad) is 2.2x the recording''s measurement
    noise (2.003 mrad, from the third differences of q): the model does not explain
    the motion (an unmodelled command delay? try --command-delay), so the parameters
    absorb model error'
  command_delay_s: 0.025
  delay_scan:
  - - 0.0
    - 0.00011448597562699912
  - - 0.005
    - 8.088338926479387e-05
  - - 0.01
    - 4.711121281745881e-05
  - - 0.015
    - 3.363806804510356e-05
  - - 0.02
    - 2.0180226464459012e-05
  - - 0.025
    - 1.871393048022552e-05
  - - 0.03
    - 3.0288127700498537e-05
  std_pct:
    kp:
    - 0.008867427290839374
    - 0.07196629820203457
    - 0.24025996079119383
    - 0.8192813601027759
    kv:
    - 0.11617557093043653
    - 0.14275309400778435
    - 0.3860886810602771
    - 1.1409606995332338
    frictionloss:
    - 0.15023253383059723
    - 0.9178776705197157
    - 0.119350343087701
    - 0.06802408199881815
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

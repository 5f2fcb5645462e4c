task: insertion
representation: pos
arch: gru
history: 1
observation:
  dim: 44
  layout:
  - q/index_0
  - q/index_1
  - q/index_2
  - q/index_3
  - q/middle_0
  - q/middle_1
  - q/middle_2
  - q/middle_3
  - q/ring_0
  - q/ring_1
  - q/ring_2
  - q/ring_3
  - q/thumb_0
  - q/thumb_1
  - q/thumb_2
  - q/thumb_3
  - prev_action/index_0
  - prev_action/index_1
  - prev_action/index_2
  - prev_action/index_3
  - prev_action/middle_0
  - prev_action/middle_1
  - prev_action/middle_2
  - prev_action/middle_3
  - prev_action/ring_0
  - prev_action/ring_1
  - prev_action/ring_2
  - prev_action/ring_3
  - prev_action/thumb_0
  - prev_action/thumb_1
  - prev_action/thumb_2
  - prev_action/thumb_3
  - index_tip/px
  - index_tip/py
  - index_tip/pz
  - middle_tip/px
  - middle_tip/py
  - middle_tip/pz
  - ring_tip/px
  - ring_tip/py
  - ring_tip/pz
  - thumb_tip/px
  - thumb_tip/py
  - thumb_tip/pz
  modules:
  - index_tip
  - middle_tip
  - ring_tip
  - thumb_tip
  normal_only: true
  joint_delay_s: 0.05
  contact_delay_s:
  - 0.05
  - 0.1
  round_trip: false
  taxel_mask: 0.0
  cop_method: paper
  cop_normal: estimate
control:
  rate_hz: 20.0
  dt_s: 0.05
  timestep_s: 0.005
  substeps: 10
action:
  dim: 16
  joint_order:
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
  scale_rad: 0.03
  ema_alpha: 0.5
  pipeline: u = scale*clip(a,-1,1); d = alpha*u + (1-alpha)*d_prev; q* = clamp(q*_prev
    + d, lower, upper)
  joint_lower_rad:
  - -0.47
  - -0.196
  - -0.174
  - -0.227
  - -0.47
  - -0.196
  - -0.174
  - -0.227
  - -0.47
  - -0.196
  - -0.174
  - -0.227
  - 0.263
  - -0.105
  - -0.189
  - -0.162
  joint_upper_rad:
  - 0.47
  - 1.61
  - 1.709
  - 1.618
  - 0.47
  - 1.61
  - 1.709
  - 1.618
  - 0.47
  - 1.61
  - 1.709
  - 1.618
  - 1.396
  - 1.163
  - 1.644
  - 1.719
  kp: 3.0
  kv: 0.1
network:
  actor_hidden_dims:
  - 256
  - 128
  rnn_type: gru
  rnn_hidden_dim: 256
  rnn_num_layers: 1

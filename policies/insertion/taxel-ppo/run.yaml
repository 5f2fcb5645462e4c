task: insertion
obs: taxel
arch: gru
history: 1
seed: 0
num_envs: 128
iterations: 41
device: cpu
preset: cpu
backend: batch
num_steps_per_env: 64
save_interval: 20
nthread: 1
torch_threads: 1
logger: tensorboard
actor_obs: actor
algorithm: ppo
teacher: ''
init_from: ''
init_from_std: 0.0
critic_warmup: 0
stage: ''
teacher_obs: teacher
teacher_model:
  hidden_dims:
  - 256
  - 128
  activation: elu
  obs_normalization: true
  rnn_type: gru
  rnn_hidden_dim: 0
  rnn_num_layers: 1
  init_std: 1.0
  output_gain: 1.0
curriculum:
  start: 1.0
  end: 1.0
  ramp_start: 0
  ramp_end: 0
distill:
  num_learning_epochs: 2
  gradient_length: 8
  learning_rate: 0.001
  max_grad_norm: 1.0
  loss_type: mse
  mix_beta: 0.0
  mix_updates: 50
  label_clip: 0.0
task_overrides:
  lead_in: 0.008
ppo:
  num_learning_epochs: 5
  num_mini_batches: 4
  clip_param: 0.2
  gamma: 0.99
  lam: 0.95
  value_loss_coef: 1.0
  entropy_coef: 0.005
  learning_rate: 0.0005
  max_grad_norm: 1.0
  use_clipped_value_loss: true
  schedule: adaptive
  desired_kl: 0.016
actor:
  hidden_dims:
  - 256
  - 128
  activation: elu
  obs_normalization: true
  rnn_type: gru
  rnn_hidden_dim: 256
  rnn_num_layers: 1
  init_std: 1.0
  output_gain: 1.0
critic:
  hidden_dims:
  - 256
  - 128
  activation: elu
  obs_normalization: true
  rnn_type: gru
  rnn_hidden_dim: 256
  rnn_num_layers: 1
  init_std: 1.0
  output_gain: 1.0

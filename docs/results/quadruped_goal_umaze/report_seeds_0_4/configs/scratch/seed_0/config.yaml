task: quadruped_goal_umaze
seed: 0
steps: 50000
registry: runs/transfer-registry
device: cpu
threads: 1
train:
  min_replay: 1000
  updates_per_step: 1
  replay_size: 1000000
  log_interval: 1000
  save_interval: 0
  save_replay: true
eval:
  interval: 5000
  episodes: 5
  deterministic: false
rollouts:
  eval: false
  train_every: 0
  render: false
tensorboard: false
agent:
  impl: auto
  hidden:
  - 128
  - 128
  q_lr: 0.0003
  sampler_lr: 0.0003
  gamma: 0.99
  alpha: 1.0
  reward_scale: 300.0
  batch_size: 128
  value_particles: 16
  value_proposal: uniform
  svgd_particles: 16
  kernel_update_ratio: 0.5
  target_update_interval: 1000
  tau: 0.005
  svgd_space: pretanh
  double_q: true
  anneal_updates: 0
  alpha_final: 0.001
name: null
transfer: all
prefill_episodes: 0
q_recentre: false
arm: scratch
jobs: 1

# @package _global_
# walker family (walker_stand, walker_walk, walker_run, walker_run_any, walker_run_backward).
# Evidence and the logs of waves 3-9: docs/results.md#family-defaults-the-experiment-logs-behind-conftask_defaults-history
#
# Wave 8: the cheetah's wave-3 agent, reward scale 100 (waves 3-4: scale 30 / 100 / 300 gave
# 289 / 325 / 368 at 100k, 100 the steadiest), the soft value's samples drawn near the sampler
# (value_proposal=policy: 2-6x less bias, wave 6), the paper's learning rates (wave 7) and
# batch 256: 606 +- 340 at 100k (seeds 0-2; SAC 847), ahead per wall-clock minute too.
agent:
  reward_scale: 100.0
  double_q: true
  svgd_space: pretanh
  tau: 0.005
  value_proposal: policy
  q_lr: 0.001
  sampler_lr: 0.0001
  batch_size: 256
steps: 100000
eval:
  interval: 5000
  episodes: 5

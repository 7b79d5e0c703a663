# @package _global_
# cheetah family (cheetah_run, cheetah_run_any, cheetah_run_backward). Evidence and the logs of
# every run behind these values: docs/results.md#family-defaults-the-experiment-logs-behind-conftask_defaults-history
#
# Reward scale 30: the steadiest rise of 3-300 on cheetah_run_any (20k steps, seed 0).
# The wave-3 agent (clipped double Q, SVGD on the pre-tanh actions, Polyak 0.005): 204 +- 47 at
# 100k on cheetah_run (seeds 0-2; SAC 213) against 135 +- 52 for single Q with a hard target
# copy, which sagged when Q overestimated; it costs ~1.7x per update (docs/performance.md).
agent:
  reward_scale: 30.0
  double_q: true
  svgd_space: pretanh
  tau: 0.005
steps: 100000
eval:
  interval: 5000
  episodes: 5

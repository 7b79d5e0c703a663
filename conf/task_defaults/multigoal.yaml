# @package _global_
# The authors' multigoal example (docs/results.md, "Multigoal"): batch 64, 32 SVGD particles,
# reward scale 0.1 (alpha = 10 at scale 1), ~10k steps, updates from 100 transitions.
agent:
  batch_size: 64
  svgd_particles: 32
  reward_scale: 0.1
steps: 10000
train:
  min_replay: 100
  log_interval: 1000
eval:
  interval: 2000
  episodes: 10
  deterministic: false

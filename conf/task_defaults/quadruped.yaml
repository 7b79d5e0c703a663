# @package _global_
# quadruped family (quadruped_run_any, quadruped_walk_away, quadruped_walk_x / y / xy,
# quadruped_goal_wall / umaze / hallway; conf/task_defaults/quadruped_move.yaml layers this
# file for the suite's quadruped_walk and quadruped_run). Evidence and logs: docs/results.md#family-defaults-the-experiment-logs-behind-conftask_defaults-history
#
# Reward scale 300 (softlearning's ant setting; rewards are at most 1 per step and at 30 Q
# barely separates actions) with the wave-3 agent: every quadruped result here used both
# (quadruped_walk 138 +- 103 at 100k, SAC 169; the walk-away skill; every goal transfer).
agent:
  reward_scale: 300.0
  double_q: true
  svgd_space: pretanh
  tau: 0.005

# @package _global_
# quadruped family (quadruped_run_any, quadruped_goal_wall, quadruped_goal_umaze,
# quadruped_goal_hallway; conf/task_defaults/quadruped_move.yaml layers this file for the
# suite's quadruped_walk and quadruped_run).
#
# Reward scale 300, softlearning's SQL setting for its ant (the paper's quadruped): the family's
# rewards are at most 1 per step, and at scale 30 the quadruped's Q barely separates actions
# (walker's table in walker.yaml: spread 0.44 per dimension at 30, 0.16 at 300). Measured at
# 300 only, no controlled comparison of scales on the quadruped (2 cores; docs/results.md):
#   quadruped_walk, wave-3 agent, seeds 0-2, 100k (`python benchmarks/learning.py --tasks
#   quadruped_walk --seeds 1 --label wave5 agent.double_q=true agent.svgd_space=pretanh
#   agent.tau=0.005 agent.reward_scale=300`, `--first-seed 1`, `--first-seed 2`): 138 +- 103
#   at 100k (48 / 250 / 117; SAC 169 +- 52), fresh episodes bimodal (walking ~570 when the
#   suite's random start lets it stand, ~10 lying);
#   quadruped_run_any, same agent, seed 0: stands after 5k steps, 500k steps did not teach it to
#   run or to right itself from the suite's random start orientation (the family now starts
#   upright, tasks/quadruped.py); from the upright start (code 3cd988d, 350k steps) it stands
#   steadily (516 / 518 on 10 fresh episodes, det / stoch: no reason to change the evaluation
#   mode) but does not run. At scale 30 (113k steps, before the reward floor) it learned
#   nothing, but that run lacked the floor too, so it does not isolate the scale;
#   quadruped_walk_away, same agent at 300, seed 0, 240k steps: walks 4.1 m from its start in
#   20 s, the first quadruped skill here that travels (docs/results.md).
# The soft value's bias is largest here (12-D actions): at quadruped-run-any@v2 (308k steps),
# V from 16 uniform samples is 87 per step below V (scaled rewards are at most 300 per step);
# the policy proposal leaves 81 (benchmarks/value_bias.py; docs/results.md).
agent:
  reward_scale: 300.0

# @package _global_
# The suite's quadruped_walk and quadruped_run (family quadruped_move: they lack the custom
# family's world-frame observations) share the quadruped family's defaults and evidence.
defaults:
  - quadruped

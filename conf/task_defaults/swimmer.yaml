# @package _global_
# swimmer family (swimmer_swimmer6, swimmer_swim_any; swimmer_swimmer15 is a family of its own,
# untuned). Evidence and logs: docs/results.md#family-defaults-the-experiment-logs-behind-conftask_defaults-history
#
# Reward scale 100: the best final of 10-300 over two seeds of 20k-step runs of the default
# agent on swimmer_swim_any (weak evidence: one of the two seeds rose and collapsed).
agent:
  reward_scale: 100.0

# @package _global_
# cheetah family (cheetah_run, cheetah_run_any, cheetah_run_backward). dm_control rewards lie
# in [0, 1] per step, so gym's HalfCheetah scale does not carry over; tuned on short runs
# (benchmarks/tune_reward_scale.py, cheetah_run_any, 20k steps, seed 0, deterministic eval):
#   scale    3: 0.3 -> 41.3 (10k) -> 1.1 at 20k   (too hot: the entropy bonus swamps the reward)
#   scale   10: 0.3 -> 79.2 (10k) -> 1.6 at 20k
#   scale   30: 0.3 -> 54.7 (10k) -> 67.1 at 20k  (steady rise: chosen)
#   scale  100: 0.3 -> 82.0 (10k) -> 50.6 at 20k  (faster start, less stable)
#   scale  300: 0.3 -> 75.8 (10k) -> 64.0 at 20k
# uniform random actions on the same evaluation seed: 23.6. Full table:
# benchmarks/results/reward_scale_cheetah_run_any.json
#
# Target updates on cheetah_run, 100k steps, seeds 0-2, deterministic eval (5 episodes every
# 5k; docs/results/learning/, `python benchmarks/learning.py --tasks cheetah_run
# --label wave1 'agent.tau=0,0.005'`): hard copy every 1000 updates 135 +- 52 at 100k, no sag
# in the mean curve (final/best 1.00); Polyak tau 0.005 81 +- 39 (final/best 0.83), with Q above
# the discounted return collected whenever a seed collapsed. The hard copy stays.
agent:
  reward_scale: 30.0
steps: 100000
eval:
  interval: 5000
  episodes: 5

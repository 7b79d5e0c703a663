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
# the discounted return collected whenever a seed collapsed. The hard copy stayed then.
#
# Clipped double Q and SVGD in the pre-tanh space, with Polyak tau 0.005 (waves 2 and 3, same
# seeds and metric; `python benchmarks/learning.py --tasks cheetah_run --label wave3
# agent.double_q=true agent.svgd_space=pretanh agent.tau=0.005`): 204 +- 47 at 100k (IQM 204
# [151, 239]; SAC anchor 213), final/best 0.98, Q within 1% of the collected return on
# average, 1% of action components at the box's faces (against 88%). Fresh episodes: 198
# deterministic, 194 stochastic. (Wall-clock for 100k, 25.8 min against 27.2 for the hard copy
# as two 1-thread runs side by side, does not compare speed: wave 1 shared the cores with other
# work; the e2e figure below does.) Double Q alone removed the collapses (wave 2: 115 +- 46 at 50k); pre-tanh SVGD
# took the sampler off the faces (140 +- 42 at 50k). It is the winner, but not the default: at
# first only the reference agent ran double Q and pre-tanh SVGD, and with it `pretrain
# task=cheetah_run` trains at 96.6 steps/s against SB3 SAC's 76.8 (1.26x; `benchmarks/run.py
# --only e2e --reps 1` while cheetah.yaml set them, 2 threads, quiet machine; the numbers are in
# benchmarks/results/e2e_reference_dq_pretanh_polyak.json), below docs/performance.md's 1.5x target that
# the fast path meets (3.13x). The fast path runs both since 7b3302d, and with them as these
# defaults `benchmarks/run.py --only e2e --reps 2` gave 1.37x (ours 107.0 / 99.7 steps/s, SB3
# 74.4 / 76.0; benchmarks/results/e2e_fast_dq_pretanh_polyak.json): double Q costs 1.5x the
# products of an update, so the target still fails and the winner stays opt-in here:
# `agent.double_q=true agent.svgd_space=pretanh agent.tau=0.005` (the shipped skill
# checkpoints/cheetah-run-any/v1 and every wave-3 result used it).
agent:
  reward_scale: 30.0
steps: 100000
eval:
  interval: 5000
  episodes: 5

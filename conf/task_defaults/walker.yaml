# @package _global_
# walker family (walker_stand, walker_walk, walker_run, walker_run_any, walker_run_backward).
# The cheetah family's best agent (clipped double Q, pre-tanh SVGD, Polyak 0.005, reward scale 30;
# conf/task_defaults/cheetah.yaml), measured on walker_walk at 100k steps, seeds 0-2,
# deterministic eval of 5 episodes every 5k (docs/results/learning/; `python
# benchmarks/learning.py --tasks walker_walk --label wave3 agent.double_q=true
# agent.svgd_space=pretanh agent.tau=0.005`): 59 +- 18 at 20k, 128 +- 24 at 50k, 289 +- 80 at
# 100k (IQM 289 [200, 354]; SAC anchor 73 / 371 (60k) / 847), final/best 0.80, still rising.
# Fresh episodes: 299 deterministic, 284 stochastic. Q tracks the collected return (gap -2%),
# the sampler is not saturated (1%), but its spread stays at 0.45-0.55 per dimension: the
# policy stays broad, which points at the temperature. The single-Q default of the first
# probe (hard copy, action-space SVGD, seed 0) gave 392 at 100k. Not tuned yet: the reward
# scale sweep (the authors' walker used 10 on gym's larger rewards, so 100-300 here) is next.
# As for cheetah, the agent above is passed as overrides until the fast path runs it.
agent:
  reward_scale: 30.0
steps: 100000
eval:
  interval: 5000
  episodes: 5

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
# probe (hard copy, action-space SVGD, seed 0) gave 392 at 100k.
#
# Reward scale (wave 4, same agent, seeds and metric; code 5b48409; `python
# benchmarks/learning.py --tasks walker_walk --label wave4 agent.double_q=true
# agent.svgd_space=pretanh agent.tau=0.005 agent.reward_scale=100` and =300):
#   scale  30:  59 +- 18 at 20k, 128 +- 24 at 50k, 289 +- 80 at 100k, final/best 0.80
#   scale 100:  66 +- 17 at 20k, 252 +- 38 at 50k, 325 +- 115 at 100k, final/best 0.88
#   scale 300: 106 +- 20 at 20k, 103 +- 48 at 50k, 368 +- 249 at 100k, final/best 1.00
# (IQM at 100k: 289 [200, 354], 325 [248, 457], 368 [193, 653]). The spread falls with the
# scale (0.44, 0.27, 0.16 per dimension), the pessimism grows (Q against the collected
# return -2%, -16%, -25%), and so does saturation at the box's faces (1%, 4%, 15%). Scale 100
# is kept: the only one better at any checkpoint beyond its CI (50k), no sag, little
# saturation. None comes near SAC's 847: the temperature was not what holds walker back.
# As for cheetah, the agent above is passed as overrides (docs/performance.md: with it the
# e2e speed target is not met).
#
# The soft value (waves 5-6, docs/results.md; benchmarks/value_bias.py): at the wave-4 scale-100
# checkpoints' states, V from K = 16 uniform samples is 14-31 per step below V (scaled rewards
# are at most 100 per step), unevenly over states; K = 50 removes a third of it. Drawing the K
# samples near the sampler (`agent.value_proposal=policy`) cuts it 2-6x, and trained with it
# (`python benchmarks/learning.py --tasks walker_walk --label wave6 agent.double_q=true
# agent.svgd_space=pretanh agent.tau=0.005 agent.value_proposal=policy`, seeds 0-2, code
# ea36c70): 104 +- 30 at 20k, 222 +- 99 at 50k, 432 +- 163 at 100k (IQM 432 [253, 571]; per
# seed 472 / 253 / 571 against wave 4's 269 / 248 / 457), final/best 0.95, fresh episodes
# 426 / 440. Ahead at every seed, intervals still overlapping, 600 not reached: kept opt-in
# until more seeds separate it. K = 50 uniform samples (wave 5, seeds 0-2): 325 / 325 / 464 at
# 100k, 371 +- 80 (IQM 371 [325, 464]; wave 4's K = 16: 269 / 248 / 457, 325 +- 115), Q gap
# -15 per step (wave 4: -16): more uniform samples leave most of the bias.
# Wave 7, wave 6 plus the paper's learning rates (agent.q_lr=0.001 agent.sampler_lr=0.0001;
# code 3cd988d, seeds 0-2): 110 +- 57 at 20k, 278 +- 53 at 50k, 474 +- 122 at 100k (IQM 474
# [354, 597]; per seed 597 / 354 / 472), final/best 1.00, fresh episodes 483 / 475: ahead of
# wave 6 on average, intervals overlapping, 600 not reached; opt-in like wave 6.
# Wave 8, wave 7 with batch 256 (code f152d0a, seeds 0-2; `python benchmarks/learning.py
# --tasks walker_walk --first-seed 0 --seeds 1 --jobs 1 --label wave8 agent.double_q=true
# agent.svgd_space=pretanh agent.tau=0.005 agent.value_proposal=policy agent.q_lr=0.001
# agent.sampler_lr=0.0001 agent.batch_size=256`, then --first-seed 1, 2): 200 +- 78 at 20k,
# 415 +- 223 at 50k, 606 +- 340 at 100k (IQM 606 [254, 931]; per seed 931 / 254 / 634),
# final/best 0.99, fresh episodes 613 / 602. Seed 1 crawls (benchmarks/walker_gait.py: 1.28
# m/s with the torso at 0.45 m, where standing pays from 1.2 m) and sat at 190-253 from 20k on;
# seed 0 walks upright (1.25 m, 1.60 m/s, 970), seed 2 stooped (0.86 m, 0.94 m/s). It costs
# 1.7x the wall-clock per step (48 against 29 min per 100k, two runs side by side) and still
# earns it per minute: at wave 7's 28.8 minutes it stood at 539 (55-60k steps) against wave
# 7's 474. Width 256 (wave 9 = wave 8 + agent.hidden=[256,256], seeds 0-2, 20k steps: 2.6 h
# per 100k here, so the budget is 20k, the wall time of ~65k wave-8 steps): 120 +- 52 at 20k
# (107 / 178 / 76; wave 8 at 20k: 200 +- 78), and at 32 wall-clock minutes 73 +- 7 against wave
# 8's 527 +- 282 (`python benchmarks/learning.py --report-only --minutes 32`): 2.9x the time per
# step, and not ahead per step either. Not a default. These are the walker
# family's defaults: they reach walker tasks only (the cheetah file, which docs/performance.md's
# e2e target runs, is untouched). Runs of docs/results.md made before wave 8 pass their agent
# in full or name their code version; at a later version add `agent.value_proposal=uniform
# agent.q_lr=0.0003 agent.sampler_lr=0.0003 agent.batch_size=128` to rerun them.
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

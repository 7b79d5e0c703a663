# @package _global_
# swimmer family (swimmer_swimmer6, swimmer_swim_any; swimmer_swimmer15 is a family of its own,
# untuned). Reward scale from short runs of the default agent on the broad task (session 8,
# code 0723d1f; `python benchmarks/tune_reward_scale.py --task swimmer_swim_any --steps 20000
# --scales 10 30 100 300 --threads 1`, then `--seed 1 --scales 30 100 --out runs/tune_s1`;
# deterministic eval of 5 episodes every 5k; benchmarks/results/reward_scale_swimmer_swim_any.json
# and reward_scale_swimmer_swim_any_seed1.json):
#   scale   10, seed 0: 10.2 -> 17.7 (10k) -> 15.7 at 20k
#   scale   30, seed 0: 10.2 -> 18.9 (10k) -> 16.1;  seed 1: 9.9 -> 84.6 (5k) -> 12.5
#   scale  100, seed 0: 10.2 -> 68.2 (10k) -> 161.3; seed 1: 9.9 -> 46.7 (10k) -> 7.8
#   scale  300, seed 0: 10.2 -> 32.5 (10k) -> 16.4
# uniform random actions on the same evaluation seed: 24.8. Scale 100 is kept: the best final
# and best point on average over the two seeds (final 84.6 against 14.3 at 30), and the only
# run that kept rising to 20k. The evidence is weak: one of its two seeds rose and collapsed
# below the random policy, as scale 30's seed 1 did; that is the default agent's rise-and-sag
# of cheetah wave 1, which the wave-3 agent (clipped double Q, pre-tanh SVGD, Polyak 0.005)
# removed there and which was not tried on the swimmer. No 100k swimmer run and no published
# SAC curve for swimmer exist here (../anchors has none).
agent:
  reward_scale: 100.0

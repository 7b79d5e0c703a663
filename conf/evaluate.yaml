task: ???               # default: the checkpoint's own task
seed: 0
episodes: 10
deterministic: false    # stochastic by default: shows every mode the policy learned
registry: null
device: cpu
threads: 0
rollouts:
  render: false
figure: true            # multigoal only: trajectories over the cost contours

hydra:
  run:
    dir: runs/${now:%Y-%m-%d_%H-%M-%S}_evaluate_${task}

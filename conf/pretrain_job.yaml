# `skilltransfer pretrain --multirun ...`: one pretrain run as a job of a Hydra launcher
# (hydra/launcher=slurm: conf/hydra/launcher/slurm.yaml; default: Hydra's basic launcher, here).
# The job composes the plain `pretrain` config again, with every check and the task's defaults.
defaults:
  - pretrain_schema
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - _self_

hydra:
  output_subdir: null  # the job's run folder holds the run's own files only
  job:
    chdir: false
  sweep:
    dir: runs/${now:%Y-%m-%d_%H-%M-%S}_pretrain_${task}
    subdir: ${hydra.job.num}

# One run of a compare-transfer sweep (skilltransfer/schema.py: CompareJobConfig): a fine-tune
# from `arm` or, for arm=scratch, training from scratch, both with the same budget and
# evaluation schedule.
defaults:
  - compare_job_schema
  - override hydra/launcher: joblib
  # leave Python logging alone: the runs print their own progress lines
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - _self_

hydra:
  job:
    chdir: false
  sweep:
    dir: runs/${now:%Y-%m-%d_%H-%M-%S}_compare_${task}/runs
    subdir: ${hydra.job.num}

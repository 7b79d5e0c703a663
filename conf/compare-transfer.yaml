# skilltransfer compare-transfer --from REF [--from REF2 ...] task=TASK seeds=N steps=S
# Keys, defaults and ranges live in skilltransfer/schema.py (`--help` lists them); every key
# of a run (budget, eval schedule, agent.*) applies to every run alike.
defaults:
  - compare-transfer_schema
  - _self_

hydra:
  run:
    dir: runs/${now:%Y-%m-%d_%H-%M-%S}_compare_${task}

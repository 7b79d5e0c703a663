# skilltransfer evaluate --from REF: keys, defaults and ranges live in skilltransfer/schema.py
# (`skilltransfer evaluate --help` lists them).
defaults:
  - evaluate_schema
  - _self_

hydra:
  run:
    dir: runs/${now:%Y-%m-%d_%H-%M-%S}_evaluate_${task}

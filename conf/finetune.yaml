# skilltransfer finetune --from REF: keys, defaults and ranges live in skilltransfer/schema.py
# (`skilltransfer finetune --help` lists them).
defaults:
  - finetune_schema
  - _self_

hydra:
  run:
    dir: runs/${now:%Y-%m-%d_%H-%M-%S}_finetune_${task}

# skilltransfer pretrain: keys, defaults and ranges live in skilltransfer/schema.py
# (`skilltransfer pretrain --help` lists them); task defaults come from conf/task_defaults/.
defaults:
  - pretrain_schema
  - _self_

hydra:
  run:
    dir: runs/${now:%Y-%m-%d_%H-%M-%S}_pretrain_${task}

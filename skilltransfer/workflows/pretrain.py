"""`skilltransfer pretrain task=T [seed=S] [steps=N] [name=NAME] [resume=REF [steps=N]]`.

A resume continues the saved run (weights, optimiser moments, RNG, env-step and update
counts, evaluation history) with its own config, into the same checkpoint version. The replay
buffer is not saved, so a resumed run refills `train.min_replay` transitions first.
"""

from __future__ import annotations

from skilltransfer.config import load_config, save_config, saved_config
from skilltransfer.errors import UserError
from skilltransfer.registry import Checkpoint, Registry
from skilltransfer.workflows.train import Initialisation, split_from, train

ALL_PARTS = ("q", "q_target", "sampler", "q_optim", "sampler_optim")


def main(argv: list[str]) -> int:
    refs, overrides = split_from(argv)
    if refs:
        raise UserError("pretrain takes no --from; to start from a checkpoint: finetune --from REF")
    run(overrides)
    return 0


def run(overrides: list[str]) -> Checkpoint:
    """Compose the pretrain config from `key=value` overrides and train: the CLI's and
    `skilltransfer.pretrain`'s one path."""
    cfg, run_dir = load_config("pretrain", overrides)
    init, name = None, cfg.name or cfg.task
    if cfg.resume:
        # Continue the saved run with its own config, in the same checkpoint version.
        tensors, checkpoint = Registry(cfg.registry).load(cfg.resume)
        stored = saved_config(checkpoint.metadata["config"])
        stored.registry = cfg.registry
        if any(o.startswith("steps=") for o in overrides):  # the one thing a resume may change
            stored.steps = cfg.steps
        cfg, name = stored, checkpoint.name
        extra = checkpoint.metadata["agent_extra"]
        init = Initialisation(tensors, extra, ALL_PARTS, checkpoint)
    save_config(cfg, run_dir)
    return train(cfg, run_dir, name=name, init=init, resume=init is not None)

"""`skilltransfer pretrain task=T [seed=S] [steps=N] [name=NAME] [resume=REF [steps=N]]`.

A resume continues the saved run (weights, optimiser moments, RNG, env-step and update
counts, evaluation history) with its own config. An unfinished checkpoint of this registry is
continued in its own version; a finished one (given more steps) or one from outside this
registry continues into a new version that records where it came from (`resumed_from`), so
nothing saved is ever written over. Other keys may only repeat the checkpoint's values. The
replay buffer saved beside the checkpoint (`train.save_replay`, in the run folder the
checkpoint's metadata names) is restored when it matches; else the resumed run refills
`train.min_replay` transitions first, and says so.
"""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf, open_dict

from skilltransfer.config import load_config, save_config, saved_config
from skilltransfer.envs import catalog
from skilltransfer.errors import UserError
from skilltransfer.registry import Checkpoint, Registry
from skilltransfer.workflows.checks import (
    check_config_types,
    check_run_folder,
    require_training_metadata,
)
from skilltransfer.workflows.compose import refuse_composite
from skilltransfer.workflows.train import Initialisation, split_from, train

ALL_PARTS = ("q", "q_target", "sampler", "q_optim", "sampler_optim")
# Keys that change how a run executes, not what it computes: a resume takes them as given.
RUNTIME_KEYS = ("registry", "threads", "device", "tensorboard", "resume", "hydra", "steps")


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
    if cfg.resume and not any(o.split("=", 1)[0].lstrip("+~") == "task" for o in overrides):
        # Compose again with the resumed run's task, so that the default run folder is
        # runs/<time>_pretrain_<its task>, not named after the default task.
        task = Registry(cfg.registry).resolve(cfg.resume).metadata.get("task")
        if isinstance(task, str) and task in catalog():
            overrides = [f"task={task}", *overrides]
            cfg, run_dir = load_config("pretrain", overrides)
    check_run_folder(run_dir)
    init, name, parent = None, cfg.name or cfg.task, None
    if cfg.resume:
        cfg, init = resume(cfg, overrides)
        name, parent = init.checkpoint.name, init.checkpoint.metadata.get("parent")
    save_config(cfg, run_dir)
    return train(cfg, run_dir, name=name, init=init, resume=init is not None, parent=parent)


def resume(cfg: DictConfig, overrides: list[str]) -> tuple[DictConfig, Initialisation]:
    """The checkpoint's own config (with the runtime keys given) and its state to continue."""
    registry = Registry(cfg.registry)
    tensors, checkpoint = registry.load(cfg.resume)
    refuse_composite(checkpoint, "resume")
    require_training_metadata(checkpoint, resume=True)
    current = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(current, dict)
    check_config_types(checkpoint, current)
    meta = checkpoint.metadata
    # On its schema: keys the checkpoint's (older) config lacks take today's defaults.
    stored = saved_config(meta["config"])
    conflicts = []
    for override in overrides:
        key = override.split("=", 1)[0].lstrip("+~")
        if key == "name":
            if cfg.name is not None and cfg.name != checkpoint.name:
                conflicts.append(f"name={cfg.name} (it is {checkpoint.name})")
        elif key.split(".")[0].split("/")[0] not in RUNTIME_KEYS:
            ours = OmegaConf.select(cfg, key, default=None)
            theirs = OmegaConf.select(stored, key, default=None)
            if ours != theirs:
                conflicts.append(f"{key}={ours} (it has {theirs})")
    if conflicts:
        raise UserError(
            f"resume={cfg.resume} continues {checkpoint.ref} with its own config, and "
            f"{', '.join(conflicts)} conflict with it; drop them, or start a new run "
            f"(finetune --from {checkpoint.ref} ... to build on it)"
        )
    with open_dict(stored):
        stored.registry = cfg.registry
        for key in ("threads", "device", "tensorboard"):
            if any(o.split("=", 1)[0].lstrip("+") == key for o in overrides):
                stored[key] = cfg[key]
        if any(o.startswith("steps=") for o in overrides):
            stored.steps = cfg.steps
    done, finished = int(meta["env_steps"]), meta.get("complete") is True
    if int(stored.steps) <= done:
        if finished:
            raise UserError(
                f"{checkpoint.ref} finished its {done} steps; give steps=N above {done} to "
                "continue it into a new version (the finished one is kept as it is)"
            )
        raise UserError(f"steps={stored.steps} is not above the {done} steps {checkpoint.ref} did")
    init = Initialisation(
        tensors,
        meta["agent_extra"],
        ALL_PARTS,
        checkpoint,
        reference=registry.reference_for(checkpoint),
        in_place=registry.is_indexed(checkpoint) and not finished,
    )
    return stored, init

"""`skilltransfer pretrain task=T [seed=S] [steps=N] [name=NAME] [resume=REF [steps=N]]`.

A resume continues the saved run (weights, optimiser moments, RNG, env-step and update
counts, evaluation history) with its own config. An unfinished checkpoint of this registry is
continued in its own version; a finished or kept one (given more steps) or one from outside this
registry continues into a new version that records where it came from (`resumed_from`), so
nothing saved is ever written over. Other keys may only repeat the checkpoint's values. The
replay buffer saved beside the checkpoint (`train.save_replay`, in the run folder the
checkpoint's metadata names) is restored when it matches; else the resumed run refills
`train.min_replay` transitions first, and says so.

`--multirun` sends the run through a Hydra launcher instead (`hydra/launcher=slurm`: SLURM via
submitit, conf/hydra/launcher/slurm.yaml): every check runs here, before submission; the
folder (hydra.run.dir, else runs/<time>_pretrain_<task>) then holds the launcher's files and
the run itself in `0/`.
"""

from __future__ import annotations

from hydra.core.hydra_config import HydraConfig
from hydra.core.utils import JobStatus
from omegaconf import DictConfig, OmegaConf, open_dict

from skilltransfer.acting import require_trained_sizes
from skilltransfer.agent.base import ALL_PARTS
from skilltransfer.checkpoint_checks import check_config_types, require_training_metadata
from skilltransfer.config import load_config, saved_config
from skilltransfer.envs import catalog
from skilltransfer.errors import UserError
from skilltransfer.registry import Checkpoint, Registry
from skilltransfer.registry.folder import is_final
from skilltransfer.workflows.arguments import override_key, override_keys, split_from
from skilltransfer.workflows.compose import refuse_composite
from skilltransfer.workflows.launch import multirun
from skilltransfer.workflows.run_folder import check_run_folder
from skilltransfer.workflows.run_setup import Initialisation
from skilltransfer.workflows.skill_agent import resumed_settings_line
from skilltransfer.workflows.train import train

# What a run reports (loggers, videos), not what it computes: a resume takes them as given.
LOGGING_KEYS = ("tensorboard", "wandb", "wandb_project", "wandb_mode", "video")
# Keys that change how a run executes, not what it computes: a resume takes them as given.
RUNTIME_KEYS = ("registry", "threads", "device", "resume", "hydra", "steps", *LOGGING_KEYS)


LAUNCH_OPTIONS = ("--multirun", "-m")


def main(argv: list[str]) -> int:
    refs, overrides = split_from([arg for arg in argv if arg not in LAUNCH_OPTIONS])
    if refs:
        raise UserError("pretrain takes no --from; to start from a checkpoint: finetune --from REF")
    if any(arg in LAUNCH_OPTIONS for arg in argv):
        submit(overrides)
    else:
        run(overrides)
    return 0


def submit(overrides: list[str]) -> str:
    """`--multirun`: this one run as a job of the launcher the overrides choose; every key,
    range and the run folder are checked first, so a mistake never waits in a queue."""
    launcher = [o for o in overrides if _is_launcher(override_key(o))]
    keys = [o for o in overrides if o not in launcher]
    sweeps = [o for o in keys if _is_sweep(o)]
    if sweeps:
        raise UserError(
            f"pretrain --multirun sends one run; {sweeps[0]} asks for several (seeds side by "
            "side: compare-transfer task=T seeds=N, which also takes hydra/launcher=slurm)"
        )
    cfg, run_dir = load_config("pretrain", keys)
    check_run_folder(run_dir)
    if cfg.resume:
        raise UserError("pretrain --multirun starts new runs; resume=REF runs without it")
    folder = run_dir.resolve()
    sweep = [*keys, *launcher, f"hydra.sweep.dir={folder}", "hydra.sweep.subdir=0"]
    print(f"pretrain --multirun: one run of {cfg.task} in {folder / '0'}", flush=True)
    (result,) = multirun("pretrain_job", run_job, sweep)
    if result.status != JobStatus.COMPLETED:
        raise UserError(f"the launched run failed: {result._return_value}")
    return str(result.return_value)


def _is_launcher(key: str) -> bool:
    """A key that chooses or configures Hydra's launcher (`hydra/launcher=slurm`)."""
    return key == "hydra/launcher" or key.startswith("hydra.launcher.")


def _is_sweep(override: str) -> bool:
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        (parsed,) = OverridesParser.create().parse_overrides([override])
    except Exception:  # load_config reports a malformed override in its own words
        return False
    return parsed.is_sweep_override()


def run_job(cfg: DictConfig) -> str:
    """The launched job (on a cluster node, perhaps): the plain pretrain in the job's folder."""
    run_dir = HydraConfig.get().runtime.output_dir
    overrides = [o for o in HydraConfig.get().overrides.task if not o.startswith("hydra")]
    return run([*overrides, f"hydra.run.dir={run_dir}"]).ref


def run(overrides: list[str]) -> Checkpoint:
    """Compose the pretrain config from `key=value` overrides and train: the CLI's and
    `skilltransfer.pretrain`'s one path."""
    cfg, run_dir = load_config("pretrain", overrides)
    if cfg.resume and "task" not in override_keys(overrides):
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
    return train(cfg, run_dir, name=name, init=init, resume=init is not None, parent=parent)


def resume(cfg: DictConfig, overrides: list[str]) -> tuple[DictConfig, Initialisation]:
    """The checkpoint's own config (with the runtime keys given) and its state to continue."""
    registry = Registry(cfg.registry)
    tensors, checkpoint = registry.load(cfg.resume)
    refuse_composite(checkpoint, "resume")
    require_training_metadata(checkpoint, resume=True)
    record = require_trained_sizes(checkpoint, tensors)  # a composite fine-tuned: its rule
    current = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(current, dict)
    check_config_types(checkpoint, current)
    meta = checkpoint.metadata
    # On its schema: keys the checkpoint's (older) config lacks take today's defaults.
    stored = saved_config(meta["config"])
    conflicts = []
    for key in override_keys(overrides):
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
    given = override_keys(overrides)
    with open_dict(stored):
        stored.registry = cfg.registry
        for key in ("threads", "device", *LOGGING_KEYS):
            if any(k.split(".")[0] == key for k in given):
                stored[key] = cfg[key]
        if "steps" in given:
            stored.steps = cfg.steps
    done, finished = int(meta["env_steps"]), meta.get("complete") is True
    if finished and int(stored.steps) <= done:
        raise UserError(
            f"{checkpoint.ref} finished its {done} steps; give steps=N above {done} to "
            "continue it into a new version (the finished one is kept as it is)"
        )
    # equal: stopped during its last evaluations, which the resumed run does again
    if int(stored.steps) < done:
        raise UserError(f"steps={stored.steps} is below the {done} steps {checkpoint.ref} did")
    init = Initialisation(
        tensors,
        meta["agent_extra"],
        ALL_PARTS,
        checkpoint,
        reference=registry.reference_for(checkpoint),
        in_place=registry.is_indexed(checkpoint) and not is_final(meta),
        notes=(resumed_settings_line(cfg, stored, checkpoint.ref),),
        composite_q=record,
    )
    return stored, init

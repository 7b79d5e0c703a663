"""The typed configuration of every training command: the one source of keys, defaults, types
and valid ranges.

Each command's Hydra config (`conf/<command>.yaml`) starts from its schema below, registered
in Hydra's ConfigStore, so Hydra refuses unknown keys and wrong types; the task's defaults
(`conf/task_defaults/`) and the command line layer on top. `skilltransfer.config.load_config`
then converts the result once into these dataclasses (`to_typed`) and checks every range, so
the trainer reads plain attributes and a bad value stops the command in one line.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass

from hydra.core.config_store import ConfigStore

from skilltransfer.agent.config import SQLConfig
from skilltransfer.options import option

TRANSFERS = ("all", "sampler", "q")
DEVICES_HELP = "cpu | cuda | cuda:N | auto (CUDA when available)"
# Runs derive seeds from `seed`: the evaluation env's seed + 10000, q_recentre's + 20000,
# compare-transfer's seed + i per run. numpy and dm_control take seeds below 2**32, so seeds
# stay below 2**31, leaving room for every offset.
SEED_LIMIT = 2**31
REGISTRY_HELP = "registry root; else $SKILLTRANSFER_REGISTRY, else ./checkpoints"


@dataclass
class TrainSection:
    min_replay: int = option(1000, "transitions collected before the first update", ge=1)
    updates_per_step: int = option(1, "SQL updates per environment step", ge=1)
    replay_size: int = option(1_000_000, "replay buffer capacity (transitions)", ge=1)
    log_interval: int = option(1000, "env steps between log lines and metrics.csv rows", ge=1)
    save_interval: int = option(0, "env steps between checkpoint saves; 0 = only at the end", ge=0)
    keep_interval: int = option(
        0, "env steps between saves kept as their own version (milestones); 0 = none", ge=0
    )
    save_replay: bool = option(
        True, "save the replay buffer with each checkpoint (run folder/replay.safetensors)"
    )
    augment_rotation: bool = option(
        False,
        "rotate each sampled transition's world-frame x-y observations by a random angle about "
        "the start (tasks whose reward is the same in every direction: skilltransfer.augment)",
    )


@dataclass
class EvalSection:
    interval: int = option(5000, "env steps between evaluations (also one at step 0)", ge=1)
    episodes: int = option(5, "episodes per evaluation", ge=1)
    deterministic: bool = option(True, "freeze the sampler's noise at zero")


@dataclass
class RolloutsSection:
    eval: bool = option(True, "log evaluation episodes to MCAP")
    train_every: int = option(0, "log every N-th training episode; 0 = none", ge=0)
    render: bool = option(False, "camera frames in the MCAP (needs MUJOCO_GL=egl or osmesa)")


@dataclass
class VideoSection:
    interval: int = option(
        0,
        "env steps between videos of one evaluation episode (run folder/videos/step_N.mp4); "
        "0 = none; MuJoCo tasks need MUJOCO_GL=egl or osmesa",
        ge=0,
    )


@dataclass
class TrainCommon:
    """Keys shared by pretrain, finetune and compare-transfer's runs."""

    task: str = option(MISSING, "task name (see `skilltransfer tasks`)")
    seed: int = option(0, "seed of the agent, the replay and the environments", ge=0, lt=SEED_LIMIT)
    steps: int = option(10_000, "environment steps", ge=1)
    registry: str | None = option(None, REGISTRY_HELP)
    device: str = option("cpu", DEVICES_HELP)
    threads: int = option(0, "torch threads; 0 = the free cores, divided by parallel jobs", ge=0)
    train: TrainSection = option(factory=TrainSection)
    eval: EvalSection = option(factory=EvalSection)
    rollouts: RolloutsSection = option(factory=RolloutsSection)
    video: VideoSection = option(factory=VideoSection)
    tensorboard: bool = option(
        False, "also log to TensorBoard (pip install 'skilltransfer[tensorboard]')"
    )
    wandb: bool = option(
        False, "also log to Weights & Biases (pip install 'skilltransfer[wandb]'): the same scalars"
    )
    wandb_project: str = option("skilltransfer", "W&B project (with wandb=true)")
    wandb_mode: str | None = option(
        None,
        "W&B mode; null = wandb's own (WANDB_MODE, else online)",
        choices=("online", "offline", "disabled"),
    )
    agent: SQLConfig = option(factory=SQLConfig)


@dataclass
class PretrainConfig(TrainCommon):
    task: str = option("multigoal", "task name (see `skilltransfer tasks`)")
    name: str | None = option(None, "checkpoint name; defaults to the task name")
    resume: str | None = option(None, "checkpoint reference to continue from (its own config)")


@dataclass
class FinetuneConfig(TrainCommon):
    name: str | None = option(None, "checkpoint name for the result; defaults to the task name")
    transfer: str = option(
        "all",
        "what is copied from --from: all (Q, target Q, sampler) | sampler | q",
        choices=TRANSFERS,
    )
    prefill_episodes: int = option(
        0, "episodes of the pretrained policy before the first update", ge=0
    )
    q_recentre: bool = option(
        False,
        "shift the transferred Q by the constant that zeroes its mean soft Bellman error on "
        "the transitions collected before the first update",
    )
    sampler_part: int = option(
        0,
        "--from a composite: the part whose sampler is trained on the composite's Q "
        "(0 = the first)",
        ge=0,
    )


@dataclass
class CompareRunKeys(FinetuneConfig):
    """Keys of every run of a compare-transfer sweep, set once on the compare command."""

    final_episodes: int = option(
        10, "episodes of a fresh evaluation of the final policy (final_eval.json); 0 = none", ge=0
    )


@dataclass
class CompareJobConfig(CompareRunKeys):
    """One run of a compare-transfer sweep."""

    arm: str = option(
        "scratch", "scratch | a checkpoint reference | frozen:REF | control:REF (its role)"
    )
    arm_index: int | None = option(
        None,
        "the arm by its index in the sweep folder's arms.json (set by compare-transfer)",
        ge=0,
    )
    jobs: int = option(1, "parallel jobs of the sweep (sets torch threads per job)", ge=1)


@dataclass
class ReportSection:
    reps: int = option(2000, "bootstrap resamples", ge=1)
    seed: int = option(0, "bootstrap seed", ge=0, lt=SEED_LIMIT)


@dataclass
class CompareConfig(CompareRunKeys):
    seeds: int = option(3, "seeds per arm: seed, seed + 1, ...", ge=1, le=10_000)
    jobs: int = option(0, "parallel runs; 0 = one per core (capped by the number of runs)", ge=0)
    scratch: bool = option(
        True, "run the from-scratch arm (false: transferred arms only, to combine with --runs)"
    )
    threshold: float | None = option(
        None, "time-to-threshold level; null = 90% of the way to scratch's final IQM"
    )
    report: ReportSection = option(factory=ReportSection)
    frozen: bool | None = option(
        None,
        "also evaluate each --from skill with no update (arm frozen:REF); null = when the "
        "scratch arm runs too",
    )
    controls: list[str] = option(
        help="skills fine-tuned like --from but reported as controls (e.g. a unimodal skill)",
        factory=list,
    )
    allow_mixed: bool = option(
        False, "join runs of several code revisions or of a modified tree into one report"
    )


@dataclass
class EvaluateRollouts:
    render: bool = option(False, "camera frames in the MCAP (needs MUJOCO_GL=egl or osmesa)")


@dataclass
class EvaluateConfig:
    task: str = option(MISSING, "task to evaluate on (default: the checkpoint's own task)")
    seed: int = option(0, "environment and policy seed", ge=0, lt=SEED_LIMIT)
    episodes: int = option(10, "episodes", ge=1)
    deterministic: bool = option(False, "freeze the noise; stochastic shows every mode")
    registry: str | None = option(None, REGISTRY_HELP)
    device: str = option("cpu", DEVICES_HELP)
    threads: int = option(0, "torch threads; 0 = the free cores", ge=0)
    rollouts: EvaluateRollouts = option(factory=EvaluateRollouts)
    video: bool = option(
        False,
        "an mp4 of the evaluated episodes (run folder/video.mp4; needs MUJOCO_GL=egl or "
        "osmesa for MuJoCo tasks)",
    )
    figure: bool = option(True, "multigoal only: trajectories over the cost contours")


SCHEMAS: dict[str, type] = {
    "pretrain": PretrainConfig,
    "finetune": FinetuneConfig,
    "evaluate": EvaluateConfig,
    "compare-transfer": CompareConfig,
    "compare_job": CompareJobConfig,
}


def register() -> None:
    """Put every schema into Hydra's ConfigStore as `<app>_schema` (idempotent)."""
    store = ConfigStore.instance()
    for app, schema in SCHEMAS.items():
        store.store(name=f"{app}_schema", node=schema)

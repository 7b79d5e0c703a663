"""What a training run is built from, checked before anything is written: its environments,
agent, replay buffer, registry entry, run record and logs.

`set_up` builds them in the order the checks need (a refused task, implementation, GL backend
or checkpoint fails before run.json, the rollout files or the logs exist), so that `train` can
take back everything a run refused at its start wrote. The evaluator, checkpointer and loop
(skilltransfer.workflows.train) then share what it built.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

from skilltransfer.acting import make_composite_q_agent
from skilltransfer.agent import make_agent, resolve_impl
from skilltransfer.agent.composite_q import composite_impl
from skilltransfer.checkpoint_checks import load_checked_state
from skilltransfer.config import to_typed
from skilltransfer.envs import ObservationFlattener, catalog, make_env, task_info
from skilltransfer.errors import UserError
from skilltransfer.provenance import provenance
from skilltransfer.registry import Checkpoint, Registry
from skilltransfer.replay_buffer import ReplayBuffer
from skilltransfer.rollouts import RolloutLogger
from skilltransfer.rollouts.video import check_rendering
from skilltransfer.runlog import RunLog, WandbSettings, require_tensorboard
from skilltransfer.schema import SEED_LIMIT, TrainCommon
from skilltransfer.workflows.progress import TRAIN_FIELDS
from skilltransfer.workflows.run_folder import write_json
from skilltransfer.workflows.specs import spec_metadata
from skilltransfer.workflows.torch_setup import setup_torch

EVAL_SEED_OFFSET = 10_000
RECENTRE_SEED_OFFSET = 20_000  # the value samples of q_recentre: not the agent's stream
VIDEO_SEED_OFFSET = 30_000  # video episodes: their own env, so evaluations stay as without
# every derived seed stays within what numpy and dm_control take (schema.SEED_LIMIT says why)
assert SEED_LIMIT + max(EVAL_SEED_OFFSET, RECENTRE_SEED_OFFSET, VIDEO_SEED_OFFSET) < 2**32


@dataclass
class Initialisation:
    """Where a run's weights come from: a resumed save or a transfer source."""

    tensors: dict[str, torch.Tensor]
    extra: dict | None
    parts: tuple[str, ...]
    checkpoint: Checkpoint
    reference: str = ""  # how children record it: NAME@vN, or a path outside this registry
    # a resume: continue the checkpoint's own version (else a new version, origin recorded)
    in_place: bool = False
    # lines for the run log, before the first step: where it starts and with which settings
    notes: tuple[str, ...] = ()
    # a composite's Q (`finetune --from COMPOSITE` and what it saves): the checked record of its
    # rule (acting.read_composite_q), which builds the agent and every save of the run holds
    composite_q: dict | None = None


def preflight(cfg: Any, name: str, version: int | None = None) -> None:
    """What a run needs only at its end or along the way, checked before its first step: the
    name, a writable registry with room for NAME (and NAME/vN, a version it continues), and
    the optional packages it asks for, and, for `train.augment_rotation`, a task with the
    symmetry it needs. (Seeds and finite values are config ranges, refused when the config
    is composed.)"""
    require_symmetry(cfg)
    Registry(getattr(cfg, "registry", None)).check_can_save(name, version)
    if getattr(cfg, "tensorboard", False):
        require_tensorboard()


def require_symmetry(cfg: Any) -> None:
    """`train.augment_rotation` only where the task's reward has no preferred direction."""
    if cfg.train.augment_rotation and not task_info(cfg.task).xy_fields:
        symmetric = sorted(t.name for t in catalog().values() if t.xy_fields)
        raise UserError(
            f"train.augment_rotation=true needs a task whose reward is the same in every "
            f"direction about the start, and {cfg.task} is not one; such tasks: "
            f"{', '.join(symmetric)}"
        )


@dataclass
class RunSetup:
    """A run's pieces, as `set_up` built them; the counters are a resumed run's (else 0)."""

    cfg: Any  # the typed config (TrainCommon or a subclass): the loop reads plain attributes
    run_dir: Path
    config_dict: dict
    family: str
    env: Any
    eval_env: Any
    video_env: Any  # None without video.interval
    flatten: ObservationFlattener
    agent: Any
    impl: str
    buffer: ReplayBuffer
    registry: Registry
    specs: dict
    run_info: dict
    eval_recorder: RolloutLogger | None
    train_recorder: RolloutLogger | None
    log: RunLog
    env_steps: int
    episodes: int
    eval_history: list[dict]
    composite_q: dict | None  # a composite's Q: its rule, recorded in every save
    version: int | None  # the version this run writes, once it has one
    resumed_from: str | None
    # wall-clock and CPU seconds: when this process started the run, and what came before
    started: float
    cpu_started: float
    wall_offset: float
    cpu_offset: float


@dataclass
class _Resumed:
    """The counters a run starts from: a resumed checkpoint's, else zero."""

    env_steps: int = 0
    episodes: int = 0
    eval_history: list[dict] = dataclasses.field(default_factory=list)
    version: int | None = None
    resumed_from: str | None = None


def set_up(
    cfg: DictConfig | TrainCommon,
    run_dir: Path,
    *,
    arm: str,
    init: Initialisation | None,
    resume: bool,
    parent: str | None,
    role: str | None,
) -> RunSetup:
    """Everything a run needs, checks first; then run.json, the rollout files and the logs."""
    typed = to_typed(cfg)  # once: the loop reads plain attributes
    device = setup_torch(typed, jobs=getattr(typed, "jobs", 1))
    run_dir.mkdir(parents=True, exist_ok=True)
    family = task_info(typed.task).family
    env = make_env(typed.task, seed=typed.seed)
    eval_env = make_env(typed.task, seed=typed.seed + EVAL_SEED_OFFSET)
    flatten = ObservationFlattener(env.observation_spec())
    act_dim = int(np.prod(env.action_spec().shape))
    composite_q = init.composite_q if init is not None else None
    agent, impl, impl_reason = _make_run_agent(typed, flatten.dim, act_dim, composite_q, device)
    # a frozen run never steps the training env: no replay to allocate
    capacity = 1 if role == "frozen" else min(typed.train.replay_size, max(typed.steps, 1))
    buffer = ReplayBuffer(capacity, flatten.dim, act_dim, typed.seed, device)
    registry = Registry(typed.registry)
    config_dict = dataclasses.asdict(typed)
    specs = spec_metadata(env, flatten)
    video_env = None
    if typed.video.interval:
        video_env = make_env(typed.task, seed=typed.seed + VIDEO_SEED_OFFSET)
        check_rendering(video_env)  # no GL backend: one line before any training
    resumed = _Resumed()
    if init is not None:
        load_checked_state(agent, init.checkpoint, init.tensors, init.extra, init.parts)
        if resume:
            resumed = _resumed(init)
    last = resumed.eval_history[-1] if resumed.eval_history else {}
    started, cpu_started = time.perf_counter(), time.process_time()

    run_info = _run_info(typed, config_dict, arm, parent, role, impl, impl_reason)
    write_json(run_dir / "run.json", run_info)
    eval_recorder, train_recorder = _recorders(typed, run_dir, parent, config_dict, env, eval_env)
    log = _run_log(typed, run_dir, config_dict, resumed.env_steps)
    log.write(f"agent: {impl} implementation ({impl_reason})")
    for note in init.notes if init is not None else ():
        log.write(note)
    return RunSetup(
        cfg=typed,
        run_dir=run_dir,
        config_dict=config_dict,
        family=family,
        env=env,
        eval_env=eval_env,
        video_env=video_env,
        flatten=flatten,
        agent=agent,
        impl=impl,
        buffer=buffer,
        registry=registry,
        specs=specs,
        run_info=run_info,
        eval_recorder=eval_recorder,
        train_recorder=train_recorder,
        log=log,
        env_steps=resumed.env_steps,
        episodes=resumed.episodes,
        eval_history=resumed.eval_history,
        composite_q=composite_q,
        version=resumed.version,
        resumed_from=resumed.resumed_from,
        started=started,
        cpu_started=cpu_started,
        wall_offset=float(last.get("wall_s") or 0.0),
        cpu_offset=float(last.get("cpu_s") or 0.0),
    )


def _make_run_agent(
    cfg: Any, obs_dim: int, act_dim: int, composite_q: dict | None, device: torch.device
) -> tuple[Any, str, str]:
    """(agent, implementation, why): `agent.impl`'s, or a composite's Q (the reference)."""
    try:
        if composite_q is not None:
            impl, impl_reason = composite_impl(cfg.agent.impl)
            agent = make_composite_q_agent(
                obs_dim, act_dim, cfg.agent, composite_q, cfg.seed, device
            )
            return agent, impl, impl_reason
        impl, impl_reason = resolve_impl(cfg.agent, device)
    except ValueError as error:
        raise UserError(str(error)) from None
    return make_agent(obs_dim, act_dim, cfg.agent, cfg.seed, device), impl, impl_reason


def _resumed(init: Initialisation) -> _Resumed:
    """A resume's counters, and which version it writes (its own, if it continues in place)."""
    meta = init.checkpoint.metadata
    resumed = _Resumed(int(meta["env_steps"]), int(meta["episodes"]))
    resumed.eval_history = list(meta.get("eval_returns", []))
    if init.in_place:
        resumed.version = init.checkpoint.version
    else:  # finished, or from another registry: never written over
        resumed.resumed_from = init.reference
    return resumed


def _run_info(
    cfg: Any,
    config_dict: dict,
    arm: str,
    parent: str | None,
    role: str | None,
    impl: str,
    impl_reason: str,
) -> dict:
    """run.json: what the run is (task, seed, arm, config), how it runs and from which code."""
    run_info = {
        "task": cfg.task,
        "seed": int(cfg.seed),
        "arm": arm,
        "source": parent if arm != "scratch" else None,
        "config": config_dict,
        "torch_threads": torch.get_num_threads(),
        "agent_impl": {"impl": impl, "why": impl_reason},
        "provenance": provenance(),
    }
    if role is not None:  # compare-transfer's runs say what their arm is for
        run_info["role"] = role
    return run_info


def _recorders(
    cfg: Any, run_dir: Path, parent: str | None, config_dict: dict, env: Any, eval_env: Any
) -> tuple[RolloutLogger | None, RolloutLogger | None]:
    """The evaluation and training rollout loggers the config asks for (None: not logged)."""
    rollout_meta = {
        "task": cfg.task,
        "seed": int(cfg.seed),
        "checkpoint": parent,
        "config": config_dict,
        **provenance(),
    }
    render = bool(cfg.rollouts.render)
    eval_recorder = (
        RolloutLogger(run_dir / "rollouts", rollout_meta, env=eval_env, render=render)
        if cfg.rollouts.eval
        else None
    )
    train_recorder = (
        RolloutLogger(run_dir / "rollouts", rollout_meta, env=env, render=render)
        if cfg.rollouts.train_every
        else None
    )
    return eval_recorder, train_recorder


def _run_log(cfg: Any, run_dir: Path, config_dict: dict, env_steps: int) -> RunLog:
    wandb = WandbSettings(cfg.wandb_project, cfg.wandb_mode, config_dict) if cfg.wandb else None
    return RunLog(
        run_dir, cfg.steps, TRAIN_FIELDS, bool(cfg.tensorboard), cfg.task, env_steps, wandb
    )

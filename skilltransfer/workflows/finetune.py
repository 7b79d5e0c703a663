"""`skilltransfer finetune --from REF task=T [steps=N] [seed=S] [transfer=all|sampler|q]
[prefill_episodes=N] [q_recentre=true]`.

Loads the checkpoint (hashes verified), refuses it unless its observation and action specs
equal the task's, and starts training from its weights with fresh optimisers and a fresh
replay buffer. The temperature and reward scale are the target task's (from its config), unless
overridden; the network sizes are the checkpoint's. `q_recentre=true` moves the transferred Q to
the new reward's level before the first update (skilltransfer.agent.recentre). The result is a
new checkpoint whose `parent` is the source, so `checkpoints lineage` shows the chain.
"""

from __future__ import annotations

from omegaconf import DictConfig, open_dict

from skilltransfer.config import load_config, save_config
from skilltransfer.envs import ObservationFlattener, make_env
from skilltransfer.errors import UserError
from skilltransfer.registry import Checkpoint, Registry
from skilltransfer.workflows.checks import check_run_folder
from skilltransfer.workflows.compose import refuse_composite
from skilltransfer.workflows.train import (
    Initialisation,
    check_compatible,
    spec_metadata,
    split_from,
    train,
)

TRANSFER_PARTS = {
    "all": ("q", "q_target", "sampler"),
    "sampler": ("sampler",),
    "q": ("q", "q_target"),
}


def transfer_variant(cfg: DictConfig) -> list[str]:
    """The transfer options that differ from a plain `transfer=all`, as `key=value` words: they
    name a compare-transfer arm beside its source, so variants of one skill stay apart."""
    words = [] if cfg.transfer == "all" else [f"transfer={cfg.transfer}"]
    if cfg.q_recentre:
        words.append("q_recentre")
    if cfg.prefill_episodes:
        words.append(f"prefill={cfg.prefill_episodes}")
    if cfg.agent.anneal_updates:
        words.append(f"anneal={cfg.agent.anneal_updates}")
    if cfg.agent.sampler_delay:
        words.append(f"sampler_delay={cfg.agent.sampler_delay}")
    return words


def prepare(ref: str, cfg: DictConfig, overrides: list[str]) -> Initialisation:
    """Load and check the source checkpoint; align the network sizes with it."""
    if cfg.q_recentre and "q" not in TRANSFER_PARTS[cfg.transfer]:
        raise UserError(
            f"q_recentre=true shifts the transferred Q, but transfer={cfg.transfer} copies none; "
            "use transfer=all or transfer=q"
        )
    registry = Registry(cfg.get("registry"))
    tensors, source = registry.load(ref)
    refuse_composite(source, "finetune")
    env = make_env(cfg.task, seed=cfg.seed)
    check_compatible(
        source, spec_metadata(env, ObservationFlattener(env.observation_spec())), cfg.task
    )
    _match_sizes(source, cfg, overrides)
    parts = TRANSFER_PARTS[cfg.transfer]
    return Initialisation(tensors, None, parts, source, registry.reference_for(source))


def _match_sizes(source: Checkpoint, cfg: DictConfig, overrides: list[str]) -> None:
    """The networks are the checkpoint's: its hidden sizes replace the config's."""
    hidden = list(source.metadata["config"]["agent"]["hidden"])
    asked = any(o.split("=", 1)[0].lstrip("+") == "agent.hidden" for o in overrides)
    if asked and list(cfg.agent.hidden) != hidden:
        raise UserError(
            f"agent.hidden={list(cfg.agent.hidden)} does not match {source.ref}'s {hidden}"
        )
    with open_dict(cfg):
        cfg.agent.hidden = hidden


def main(argv: list[str]) -> int:
    refs, overrides = split_from(argv)
    if len(refs) != 1:
        raise UserError("finetune needs exactly one --from REF (NAME, NAME@vN or a path)")
    run(refs[0], overrides)
    return 0


def run(ref: str, overrides: list[str]) -> Checkpoint:
    """Compose the finetune config from `key=value` overrides and train from `ref`: the CLI's
    and `skilltransfer.finetune`'s one path."""
    cfg, run_dir = load_config("finetune", overrides)
    check_run_folder(run_dir)
    init = prepare(ref, cfg, overrides)
    save_config(cfg, run_dir)
    source = init.reference
    return train(cfg, run_dir, name=cfg.name or cfg.task, arm=source, init=init, parent=source)

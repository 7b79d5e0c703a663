"""A checkpoint's own agent settings as the defaults of every run that starts from it.

A skill's networks and their update were shaped by the agent it was trained with (its
`metadata.json` config.agent): continuing or fine-tuning it with another family default (a
single Q where it had two, another SVGD space or target rate) quietly changes the algorithm
under it. So `finetune --from`, compare-transfer's transferred arms, `evaluate` and
`pretrain resume=` take those settings, say so in one line, and let the command line override
them (except `agent.hidden`, which must match the weights), warning when an override changes
what the skill was trained with.
"""

from __future__ import annotations

import json
from dataclasses import fields
from typing import Any

from omegaconf import DictConfig, OmegaConf, open_dict

from skilltransfer.acting import is_composite
from skilltransfer.agent.config import SQLConfig
from skilltransfer.errors import UserError
from skilltransfer.registry import Checkpoint
from skilltransfer.workflows.arguments import override_keys

# Choices of one run, not of the skill: how the update executes, and the fine-tuning schedule.
RUN_KEYS = frozenset({"impl", "anneal_updates", "alpha_final", "sampler_delay"})
SKILL_KEYS = tuple(f.name for f in fields(SQLConfig) if f.name not in RUN_KEYS)


def explicit_agent_keys(overrides: list[str]) -> set[str]:
    """The agent keys the command line sets (`agent.tau=...`, `+agent.tau=...`)."""
    keys = override_keys(overrides)
    return {key.removeprefix("agent.") for key in keys if key.startswith("agent.")}


def saved_agent(checkpoint: Checkpoint) -> dict[str, Any]:
    """The skill keys the checkpoint recorded (an older one may lack some: those are not
    taken)."""
    return skill_settings(checkpoint.metadata["config"]["agent"])  # checked by then


def skill_settings(agent: dict[str, Any]) -> dict[str, Any]:
    """The skill keys of a recorded agent config."""
    return {key: agent[key] for key in SKILL_KEYS if key in agent}


def take_skill_agent(cfg: DictConfig, checkpoint: Checkpoint, overrides: list[str]) -> list[str]:
    """Give `cfg.agent` the checkpoint's settings except where the command line set a key;
    returns the log lines: what was taken, then one warning per override that departs from it.

    `agent.hidden` given and different is refused: the weights have the checkpoint's sizes.
    """
    return take_agent_settings(cfg, checkpoint.ref, saved_agent(checkpoint), overrides)


def take_agent_settings(
    cfg: DictConfig, ref: str, saved: dict[str, Any], overrides: list[str]
) -> list[str]:
    """`take_skill_agent` from the settings `saved` of the skill `ref` names (a checkpoint's,
    or a composite's part's)."""
    explicit = explicit_agent_keys(overrides)
    taken: dict[str, Any] = {}
    departures: list[str] = []
    with open_dict(cfg):
        for key, theirs in saved.items():
            ours = _plain(cfg.agent[key])
            if ours == theirs:
                continue
            if key not in explicit:
                cfg.agent[key] = theirs
                taken[key] = theirs
            elif key == "hidden":
                raise UserError(
                    f"agent.hidden={_show(ours)} does not match {ref}'s "
                    f"{_show(theirs)} (the weights have its sizes); leave agent.hidden out"
                )
            else:
                departures.append(departure_warning(ref, key, ours, theirs))
    return [settings_line(ref, taken), *departures]


def departed_settings(checkpoint: Checkpoint, cfg: DictConfig) -> list[str]:
    """`key=value` for each of `cfg.agent`'s settings that differs from what `checkpoint` was
    trained with, once `take_skill_agent` has given it the skill's settings wherever the command
    line left them: so every difference left is an override. Fine-tuned so, a compare-transfer
    arm is not the plain arm of that skill."""
    if is_composite(checkpoint):  # its parts' settings apply (composite_start)
        return []
    saved = saved_agent(checkpoint)
    ours = {key: _plain(cfg.agent[key]) for key in saved}
    return [f"{key}={_show(ours[key])}" for key in saved if ours[key] != saved[key]]


def settings_line(ref: str, taken: dict[str, Any]) -> str:
    """'agent settings from REF: double_q=true tau=0.005' (the ones that differ from the
    defaults they replaced)."""
    if not taken:
        return f"agent settings from {ref}: the same as the defaults here"
    return f"agent settings from {ref}: " + " ".join(f"{k}={_show(v)}" for k, v in taken.items())


def departure_warning(ref: str, key: str, ours: Any, theirs: Any) -> str:
    if key == "double_q" and theirs is True:
        change = f"drops the second Q network {ref} was trained with"
    else:
        change = f"changes what {ref} was trained with ({key}={_show(theirs)})"
    return f"warning: agent.{key}={_show(ours)} {change}"


def resumed_settings_line(cfg: DictConfig, stored: DictConfig, ref: str) -> str:
    """A resume's line: the checkpoint's settings that differ from the defaults composed here."""
    theirs = {key: _plain(stored.agent[key]) for key in SKILL_KEYS}
    return settings_line(ref, {k: v for k, v in theirs.items() if _plain(cfg.agent[k]) != v})


def evaluated_settings_line(checkpoint: Checkpoint) -> str:
    """evaluate's line: the checkpoint's settings that differ from the agent's own defaults
    (a composite, which has no agent config of its own: its rule, as loading checked it)."""
    if is_composite(checkpoint):
        rule = checkpoint.metadata["composite"]
        parts = ", ".join(str(part.get("ref")) for part in rule["parts"])
        return (
            f"{checkpoint.ref}: {rule['mode'].upper()} of {parts}, acting by importance "
            f"resampling ({rule['particles']} particles per part)"
        )
    defaults = SQLConfig().to_dict()
    saved = saved_agent(checkpoint)
    return settings_line(checkpoint.ref, {k: v for k, v in saved.items() if defaults[k] != v})


def _plain(value: Any) -> Any:
    """A config value as plain Python (a ListConfig as a list), comparable to saved JSON."""
    if OmegaConf.is_config(value):
        return OmegaConf.to_container(value)
    return value


def _show(value: Any) -> str:
    """As the command line writes it: true, 0.005, pretanh, [128, 128]."""
    return value if isinstance(value, str) else json.dumps(value)

"""Training from Python: `skilltransfer.pretrain(...)` and `skilltransfer.finetune(...)`, and
`skilltransfer.compose(...)`, a new skill from stored ones without training.

Both build the same `key=value` overrides the CLI takes and run the CLI's own code path
(`workflows.pretrain.run`, `workflows.finetune.run`), so a script and a shell command with the
same settings train the same run. Any config key of `conf/` goes in `config`, dotted:

    skilltransfer.pretrain("multigoal", steps=2000, config={"agent.alpha": 0.5})
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from typing import Any

from skilltransfer.registry import Checkpoint


def pretrain(
    task: str,
    *,
    steps: int | None = None,
    seed: int | None = None,
    name: str | None = None,
    registry: str | os.PathLike[str] | None = None,
    run_dir: str | os.PathLike[str] | None = None,
    config: Mapping[str, Any] | None = None,
) -> Checkpoint:
    """Train a skill on `task` from scratch, as `skilltransfer pretrain task=TASK ...`.

    Args:
        task: a catalog task (`skilltransfer tasks`).
        steps, seed, name, registry: as the config keys of the same names (None: default).
        run_dir: the run folder (default runs/<time>_pretrain_<task>).
        config: more config keys, dotted (`{"eval.interval": 500, "agent.alpha": 0.5}`).

    Returns:
        The saved checkpoint (`.ref` is `NAME@vN`), ready for `load_policy`.

    Raises:
        skilltransfer.errors.UserError: unknown task or key, or a value of the wrong type.
    """
    overrides = _overrides(task, steps, seed, name, registry, run_dir, config)
    from skilltransfer.workflows import pretrain as workflow

    return workflow.run(overrides)


def finetune(
    source: str | os.PathLike[str],
    task: str,
    *,
    steps: int | None = None,
    seed: int | None = None,
    name: str | None = None,
    registry: str | os.PathLike[str] | None = None,
    run_dir: str | os.PathLike[str] | None = None,
    config: Mapping[str, Any] | None = None,
) -> Checkpoint:
    """Train on `task` starting from checkpoint `source`, as `skilltransfer finetune --from`.

    The source's observation and action specs must equal the task's (same family); the result
    records `source` as its parent. Arguments as for `pretrain`; `config={"transfer": "sampler"}`
    copies only the sampler.
    """
    overrides = _overrides(task, steps, seed, name, registry, run_dir, config)
    from skilltransfer.workflows import finetune as workflow

    return workflow.run(os.fspath(source), overrides)


def compose(
    parts: Sequence[str | os.PathLike[str]],
    mode: str,
    name: str,
    *,
    weights: Sequence[float] | None = None,
    particles: int | None = None,
    task: str | None = None,
    registry: str | os.PathLike[str] | None = None,
) -> Checkpoint:
    """The AND / OR of stored skills as a new checkpoint, as `skilltransfer compose` (no
    training; docs/compose.md). `weights`: one per part, > 0, summing to 1 (default equal);
    `particles`: candidates per part for each action (default 16)."""
    from skilltransfer.workflows import compose as workflow

    return workflow.run(
        [os.fspath(p) for p in parts],
        mode=mode,
        name=name,
        weights=weights,
        particles=workflow.DEFAULT_PARTICLES if particles is None else particles,
        task=task,
        registry=registry,
    )


def _overrides(
    task: str,
    steps: int | None,
    seed: int | None,
    name: str | None,
    registry: str | os.PathLike[str] | None,
    run_dir: str | os.PathLike[str] | None,
    config: Mapping[str, Any] | None,
) -> list[str]:
    values: dict[str, Any] = {"task": task, "steps": steps, "seed": seed, "name": name}
    values["registry"] = None if registry is None else os.fspath(registry)
    values["hydra.run.dir"] = None if run_dir is None else os.fspath(run_dir)
    values.update(config or {})
    return [f"{key}={_value(value)}" for key, value in values.items() if value is not None]


def _value(value: Any) -> str:
    """A Python value as Hydra's override grammar reads it back (strings always quoted)."""
    if isinstance(value, str | os.PathLike):
        return json.dumps(os.fspath(value))  # a double-quoted string, escapes included
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ",".join(_value(item) for item in value) + "]"
    return repr(value)

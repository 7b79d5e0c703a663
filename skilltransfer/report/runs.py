"""Read finished training runs back from disk and put their evaluation curves on one grid.

A run folder (written by the training code) holds:

- `eval.csv`: header `env_steps,return_mean,return_std,episodes`, one row per evaluation;
- `run.json`: at least `{"task", "seed", "arm", "source", "config", "provenance"}`, where `arm` is
  `"scratch"` or the source checkpoint reference (e.g. `"cheetah_run_any@v1"`), and, once the run
  has finished, `"checkpoint"` (the reference of the checkpoint it saved). `"role"` says what the
  arm is for (ROLES); folders written before roles existed are `scratch` or `transferred` by arm;
- `final_eval.json` (optional): `{"env_steps", "episodes", "returns", "return_mean"}`, a fresh
  evaluation of the final policy over more episodes than the curve's points; a report's final
  return uses it when every run has one;
- `config.yaml`: the resolved training config.

Only `eval.csv` and `run.json` are needed to rebuild a report; `config.yaml` is copied into the
report when present.
"""

from __future__ import annotations

import csv
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skilltransfer.errors import UserError

SCRATCH = "scratch"
FROZEN_PREFIX = "frozen:"  # the arm of skill REF evaluated with no update: frozen:REF
EVAL_FILE = "eval.csv"
RUN_FILE = "run.json"
CONFIG_FILE = "config.yaml"
FINAL_EVAL_FILE = "final_eval.json"
# scratch: the baseline; transferred: fine-tuned from a skill; frozen: the skill evaluated on the
# task with no update at all; control: fine-tuned from a skill that is not the one under test
# (e.g. a unimodal skill), compared against like scratch is.
ROLES = ("scratch", "transferred", "frozen", "control")


@dataclass(frozen=True, eq=False)  # eq=False: numpy arrays have no single truth value
class Run:
    """One finished training run: its identity and its evaluation curve."""

    path: Path
    arm: str  # "scratch" or the source checkpoint reference
    task: str
    seed: int
    steps: np.ndarray  # env steps of each evaluation, strictly increasing
    returns: np.ndarray  # mean evaluation return at each of `steps`
    config: dict[str, Any]
    source: str | None
    provenance: dict[str, Any] = field(default_factory=dict)
    checkpoint: str | None = None  # the checkpoint the run saved, once it finished
    role: str = ""  # one of ROLES; empty: derived from the arm
    final_eval: dict[str, Any] | None = None  # final_eval.json, when the run wrote one

    def __post_init__(self) -> None:
        if not self.role:  # frozen dataclass: set once, here
            object.__setattr__(self, "role", SCRATCH if self.arm == SCRATCH else "transferred")


def load_run(path: Path) -> Run:
    """Read one run folder; raise `UserError` naming the file if anything is missing or bad."""
    path = Path(path)
    if not path.is_dir():
        raise UserError(f"run folder not found: {path}")
    info = _read_run_json(path / RUN_FILE)
    steps, returns = _read_eval_csv(path / EVAL_FILE)
    return Run(
        path=path.resolve(),
        arm=str(info["arm"]),
        task=str(info["task"]),
        seed=int(info["seed"]),
        steps=steps,
        returns=returns,
        config=dict(info.get("config") or {}),
        source=None if info.get("source") is None else str(info["source"]),
        provenance=dict(info.get("provenance") or {}),
        checkpoint=None if info.get("checkpoint") is None else str(info["checkpoint"]),
        role=str(info.get("role") or ""),
        final_eval=_read_final_eval(path / FINAL_EVAL_FILE),
    )


def find_runs(dirs: list[Path]) -> list[Run]:
    """Load every run under `dirs`, sorted scratch first, then by arm and seed.

    Each entry of `dirs` is a run folder or a folder searched recursively for run folders
    (a folder holding both `run.json` and `eval.csv`). The runs must share one task, include a
    scratch arm, and have at most one run per (arm, seed).
    """
    if not dirs:
        raise UserError("no run folders given")
    folders: dict[Path, None] = {}  # an ordered set: the same folder may be reachable twice
    for directory in map(Path, dirs):
        if not directory.is_dir():
            raise UserError(f"run folder not found: {directory}")
        found = _run_folders_under(directory)
        if not found:
            raise UserError(f"no run folders ({RUN_FILE} + {EVAL_FILE}) under {directory}")
        folders.update((folder.resolve(), None) for folder in found)

    runs = [load_run(folder) for folder in folders]
    tasks = sorted({run.task for run in runs})
    if len(tasks) > 1:
        raise UserError(f"runs are from different tasks ({', '.join(tasks)}); pass one task's runs")
    seen: dict[tuple[str, int], Path] = {}
    for run in runs:
        key = (run.arm, run.seed)
        if key in seen:
            raise UserError(
                f"two runs of arm {run.arm} seed {run.seed}: {seen[key]} and {run.path}"
            )
        seen[key] = run.path
    if not any(run.arm == SCRATCH for run in runs):
        arms = ", ".join(sorted({run.arm for run in runs}))
        raise UserError(f"no '{SCRATCH}' arm among the runs (found: {arms}); a baseline is needed")
    return sorted(runs, key=lambda run: (run.arm != SCRATCH, run.arm, run.seed))


def group_by_arm(runs: list[Run]) -> dict[str, list[Run]]:
    """Group runs by arm: scratch first, then the other arms by name; seeds ascending in each."""
    ordered = sorted(runs, key=lambda run: (run.arm != SCRATCH, run.arm, run.seed))
    groups: dict[str, list[Run]] = {}
    for run in ordered:
        groups.setdefault(run.arm, []).append(run)
    return groups


def align_curves(runs_by_arm: dict[str, list[Run]]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Put every run's curve on one grid of env steps: `(grid, {arm: returns[seed, step]})`.

    The rule: the grid is the evaluation steps of the scratch run with the lowest seed. Each
    curve is linearly interpolated onto it (`np.interp`); past a curve's own first or last
    evaluation the nearest evaluation is held. That absorbs runs whose schedule is the same but
    whose evaluations land a few steps apart (or that do or do not evaluate at step 0); a run whose
    first or last evaluation is more than one evaluation interval (the median gap of the grid)
    away from the grid's ends has a different schedule, and is refused rather than extrapolated.
    """
    if not runs_by_arm.get(SCRATCH):
        raise UserError(f"no '{SCRATCH}' arm among the runs")
    grid = min(runs_by_arm[SCRATCH], key=lambda run: run.seed).steps.astype(float)
    interval = float(np.median(np.diff(grid))) if len(grid) > 1 else 0.0
    curves: dict[str, np.ndarray] = {}
    for arm, runs in runs_by_arm.items():
        for run in runs:
            start_gap = abs(float(run.steps[0]) - grid[0])
            end_gap = abs(float(run.steps[-1]) - grid[-1])
            if max(start_gap, end_gap) > interval:
                raise UserError(
                    f"run {run.path} evaluates env steps {run.steps[0]:g}..{run.steps[-1]:g} but "
                    f"the scratch grid spans {grid[0]:g}..{grid[-1]:g}; runs of one comparison "
                    "need the same training length and evaluation schedule"
                )
        curves[arm] = np.stack([np.interp(grid, run.steps, run.returns) for run in runs])
    return grid, curves


def _run_folders_under(directory: Path) -> list[Path]:
    """Run folders at or below `directory`, in sorted order; no descent into a run folder."""
    found = []
    for root, subdirs, files in os.walk(directory):
        if RUN_FILE in files and EVAL_FILE in files:
            found.append(Path(root))
            subdirs.clear()
        subdirs.sort()  # os.walk order is filesystem order; sort it so results are reproducible
    return found


def _read_run_json(path: Path) -> dict[str, Any]:
    """Parse run.json and check the keys a report needs."""
    try:
        info = json.loads(path.read_text())
    except FileNotFoundError:
        raise UserError(f"missing {path}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise UserError(f"cannot read {path}: {error}") from None
    if not isinstance(info, dict):
        raise UserError(f"{path} should hold a JSON object")
    missing = [key for key in ("task", "seed", "arm") if key not in info]
    if missing:
        raise UserError(f"{path} lacks {', '.join(missing)}")
    if not isinstance(info["seed"], int) or isinstance(info["seed"], bool):
        raise UserError(f"{path}: seed should be an integer, got {info['seed']!r}")
    role = info.get("role")
    if role is not None and role not in ROLES:
        raise UserError(f"{path}: role {role!r} is none of {', '.join(ROLES)}")
    if (role == SCRATCH) != (info["arm"] == SCRATCH) and role is not None:
        raise UserError(f"{path}: role {role!r} does not fit arm {info['arm']!r}")
    return info


def _read_final_eval(path: Path) -> dict[str, Any] | None:
    """final_eval.json if the run wrote one (None if not); refuse one that is malformed."""
    if not path.is_file():
        return None
    try:
        info = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise UserError(f"cannot read {path}: {error}") from None
    returns = info.get("returns") if isinstance(info, dict) else None
    if (
        not isinstance(returns, list)
        or not returns
        or not all(isinstance(r, int | float) and math.isfinite(r) for r in returns)
    ):
        raise UserError(f"{path} should hold a non-empty list of finite returns")
    return {**info, "return_mean": float(np.mean(returns)), "episodes": len(returns)}


def code_state(run: Run) -> str:
    """The code a run was trained with (`code_state_of` its provenance)."""
    return code_state_of(run.provenance)


def code_state_of(provenance: dict[str, Any]) -> str:
    """Code as one word: `REVISION`, `REVISION+modified:DIGEST` (a tree with uncommitted
    changes; DIGEST starts the SHA-256 of `git diff HEAD`), or `unknown` (no git checkout)."""
    git = provenance.get("git")
    if not isinstance(git, dict) or not git.get("revision"):
        return "unknown"
    state = str(git["revision"])[:12]
    if git.get("dirty"):
        state += f"+modified:{str(git.get('diff_sha256') or 'unknown')[:12]}"
    return state


def check_one_revision(runs: list[Run], allow_mixed: bool) -> dict[str, Any]:
    """Refuse runs of more than one code state, or of a modified tree, unless `allow_mixed`.

    Returns what a report records: `{"states": {state: count}, "mixed": bool}`, where mixed
    means more than one state or a modified tree (and was allowed).
    """
    states: dict[str, int] = {}
    for run in runs:
        states[code_state(run)] = states.get(code_state(run), 0) + 1
    mixed = len(states) > 1 or any("+modified" in state for state in states)
    if mixed and not allow_mixed:
        found = ", ".join(f"{state} ({count} runs)" for state, count in sorted(states.items()))
        raise UserError(
            f"runs of more than one code revision or of a modified tree: {found}; one report "
            "needs one clean revision (pass allow_mixed=true to join them anyway)"
        )
    return {"states": dict(sorted(states.items())), "mixed": mixed}


def _read_eval_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Parse eval.csv into (env steps, mean returns); steps must strictly increase."""
    steps: list[float] = []
    returns: list[float] = []
    try:
        with path.open(newline="") as file:
            reader = csv.DictReader(file)
            header = reader.fieldnames or []
            if "env_steps" not in header or "return_mean" not in header:
                raise UserError(f"{path} needs columns env_steps and return_mean, has {header}")
            for line, row in enumerate(reader, start=2):
                try:
                    step, value = float(row["env_steps"]), float(row["return_mean"])
                except (TypeError, ValueError):
                    raise UserError(f"{path} line {line}: not a number") from None
                if not (math.isfinite(step) and math.isfinite(value)):
                    raise UserError(f"{path} line {line}: non-finite value")
                if steps and step <= steps[-1]:
                    raise UserError(f"{path} line {line}: env_steps must increase")
                steps.append(step)
                returns.append(value)
    except FileNotFoundError:
        raise UserError(f"missing {path}") from None
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise UserError(f"cannot read {path}: {error}") from None
    if not steps:
        raise UserError(f"{path} has no evaluations")
    return np.array(steps), np.array(returns)

"""Which goal the multigoal arms go to: exploratory, beside the plan's claims (README).

    python docs/results/transfer/multigoal_goals.py --registry R --work W --out goals.json

Every checkpoint in R that a compare-transfer sweep on multigoal_up saved
(`multigoal_up-scratch-seedS`, `multigoal_up-from-SKILL[-variant]-seedS`), and the skills
mg-maxent and mg-cold as they are (frozen), run 100 stochastic episodes on multigoal_up from the
origin with `skilltransfer evaluate` (environment and policy seed 30000, run folders under W);
its summary.json's final positions say where each episode ended: within the goal radius of
one of the four goals (only (0, 5) pays and ends the episode; the others are where a policy that
kept another mode sits), or none. Written: {arm: {seed: counts}} and, per arm, the mean number
of the 100 episodes that reached (0, 5).
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import numpy as np

from skilltransfer.cli import main as cli
from skilltransfer.registry import Registry
from skilltransfer.tasks.multigoal import ALL_GOALS, MultiGoal

TASK = "multigoal_up"
TARGET = "(0.0, 5.0)"
EPISODES, SEED = 100, 30000
TRAINED = re.compile(rf"{TASK}-(scratch|from-.+)-seed([0-9]+)")


def goal_counts(ref: str, registry: str, folder: Path) -> dict:
    argv = [f"--from={ref}", f"task={TASK}", f"episodes={EPISODES}", f"seed={SEED}"]
    argv += [f"registry={registry}", "threads=1", "figure=false", f"hydra.run.dir={folder}"]
    if cli(["evaluate", *argv]) != 0:
        raise SystemExit(f"evaluate failed for {ref}")
    ends = np.array(json.loads((folder / "summary.json").read_text())["final_positions"])
    distances = np.linalg.norm(ends[:, None, :] - np.array(ALL_GOALS)[None], axis=-1)
    nearest, within = distances.argmin(axis=1), distances.min(axis=1) < MultiGoal.goal_radius
    counts = {str(goal): int(np.sum(within & (nearest == i))) for i, goal in enumerate(ALL_GOALS)}
    return {**counts, "none": int(np.sum(~within))}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--registry", required=True)
    parser.add_argument("--work", type=Path, required=True, help="evaluate's run folders")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    arms: dict[str, dict[str, dict]] = {}
    for checkpoint in Registry(args.registry).list():
        match = TRAINED.fullmatch(checkpoint.name)
        if match:
            arm, seed = match.group(1), match.group(2)
        elif checkpoint.name in ("mg-maxent", "mg-cold"):
            arm, seed = f"frozen:{checkpoint.name}", "-"
        else:
            continue
        folder = args.work / f"{checkpoint.name}-v{checkpoint.version}"
        arms.setdefault(arm, {})[seed] = goal_counts(checkpoint.ref, args.registry, folder)
    means = {
        arm: sum(c[TARGET] for c in by_seed.values()) / len(by_seed)
        for arm, by_seed in arms.items()
    }
    result = {"task": TASK, "episodes": EPISODES, "seed": SEED, "target": TARGET, "arms": arms}
    result["mean_at_target"] = means
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    for arm, mean in sorted(means.items()):
        print(f"{arm:40s} {mean:6.1f} of {EPISODES} at {TARGET} (n={len(arms[arm])})")


if __name__ == "__main__":
    main()

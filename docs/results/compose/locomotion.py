"""The locomotion pair's measurements of plan_locomotion.md: quadruped +x AND +y.

    PYTHONPATH=. python docs/results/compose/locomotion.py --registry R --seeds 0 1

Needs the parts walkx-sS and walky-sS in the registry; composes walkxy-sS there (once, AND,
equal weights, 16 particles per part), and measures scratch xy-sS where it exists. Every arm
runs 20 stochastic episodes of quadruped_walk_xy from environment seed S (the same starts for
every arm of a seed); each part also runs 20 on its own task. Per episode: the return and the
torso's displacement after 20 s. The seeds given replace their entries in
results_locomotion.json (or --out); then comparisons_locomotion.json beside it: the plan's three
paired sign-flip tests, Holm over the three, on the seeds where both arms are measured.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch
from run import paired_row, run_episodes, with_holm  # the multigoal script beside this one

from skilltransfer.errors import UserError
from skilltransfer.registry import Registry
from skilltransfer.workflows import compose

HERE = Path(__file__).parent
EPISODES = 20
TASK = "quadruped_walk_xy"
PARTS = {"walkx": ("quadruped_walk_x", (1.0, 0.0)), "walky": ("quadruped_walk_y", (0.0, 1.0))}
COMPOSITE, SCRATCH = "walkxy", "xy"
COMPARISONS = [(COMPOSITE, "walkx"), (COMPOSITE, "walky"), (COMPOSITE, SCRATCH)]


def summary(paths: list[np.ndarray], returns: list[float], axis: tuple | None = None) -> dict:
    """Mean return and where the torso went: each episode's displacement, its mean length and
    the mean direction (degrees from +x, of the mean displacement vector)."""
    moves = np.array([path[-1] - path[0] for path in paths])
    mean = moves.mean(axis=0)
    result = {
        "mean_return": round(float(np.mean(returns)), 4),
        "returns": [round(r, 3) for r in returns],
        "displacements": np.round(moves, 3).tolist(),
        "mean_length": round(float(np.linalg.norm(moves, axis=1).mean()), 3),
        "mean_direction_deg": round(math.degrees(math.atan2(mean[1], mean[0])), 1),
    }
    if axis is not None:
        result["mean_along_axis"] = round(float((moves @ np.array(axis)).mean()), 3)
    return result


def brief(outcome: dict) -> dict:
    """An outcome without its per-episode lists, for the progress lines."""
    lists = ("returns", "displacements")
    return {k: brief(v) if isinstance(v, dict) else v for k, v in outcome.items() if k not in lists}


def composite(registry: Registry, seed: int) -> str:
    name = f"{COMPOSITE}-s{seed}"
    try:
        return registry.resolve(name).ref
    except UserError:
        parts = [f"{part}-s{seed}" for part in PARTS]
        return compose.run(parts, mode="and", name=name, task=TASK, registry=registry).ref


def measure(registry: Registry, seed: int) -> dict:
    """{arm: outcome} for one seed; a part's outcome also holds `own_task`."""
    refs = {part: registry.resolve(f"{part}-s{seed}").ref for part in PARTS}
    refs[COMPOSITE] = composite(registry, seed)
    if f"{SCRATCH}-s{seed}" in {c.name for c in registry.list()}:
        refs[SCRATCH] = registry.resolve(f"{SCRATCH}-s{seed}").ref
    results: dict = {}
    for arm, ref in refs.items():
        paths, returns = run_episodes(ref, registry, TASK, seed, False, EPISODES)
        results[arm] = {"ref": ref, **summary(paths, returns)}
        if arm in PARTS:
            task, axis = PARTS[arm]
            paths, returns = run_episodes(ref, registry, task, seed, False, EPISODES)
            results[arm]["own_task"] = {"task": task, **summary(paths, returns, axis)}
        print(seed, arm, json.dumps(brief(results[arm])), flush=True)
    return results


def comparisons(results: dict) -> list[dict]:
    rows = []
    for a, b in COMPARISONS:
        pairs = sorted((int(s), r[a], r[b]) for s, r in results.items() if a in r and b in r)
        diffs = [first["mean_return"] - second["mean_return"] for _, first, second in pairs]
        metric = f"mean return, {EPISODES} stochastic episodes"
        rows.append(paired_row(TASK, a, b, metric, [seed for seed, _, _ in pairs], diffs))
    return with_holm(rows)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--registry", required=True)
    parser.add_argument("--seeds", type=int, nargs="+", required=True)
    parser.add_argument("--out", type=Path, default=HERE / "results_locomotion.json")
    args = parser.parse_args()
    torch.set_num_threads(1)
    registry = Registry(args.registry)
    results: dict = json.loads(args.out.read_text()) if args.out.exists() else {}
    for seed in args.seeds:
        results[str(seed)] = measure(registry, seed)
    results = dict(sorted(results.items(), key=lambda kv: int(kv[0])))
    args.out.write_text(json.dumps(results, indent=1) + "\n")
    rows = comparisons(results)
    (args.out.parent / "comparisons_locomotion.json").write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()

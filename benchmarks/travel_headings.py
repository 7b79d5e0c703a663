"""How far a quadruped skill travels from evenly spread start headings (issue 24, travel).

    python benchmarks/travel_headings.py REF [--registry DIR] [--headings 24] [--offset 0]
        [--seed 300] [--out summary.json]

A skill that walks wherever it faces ends in the directions its start headings point to, so on
20 random starts its ends per quadrant follow how those 20 headings fell (environment seed
200's put 1 of 20 in the first quadrant). Here episode k starts at heading OFFSET + k * 360 / N
degrees (the task's `start_yaw`; everything else as `skilltransfer evaluate seed=SEED
deterministic=true`), so every direction is asked for equally. It writes evaluate's summary
fields (`returns`, `final_positions`, `displacements`, `path_lengths`, which
benchmarks/travel.py reads) plus `start_headings_deg`, and prints, per quadrant of start
headings, the mean distance travelled.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

import skilltransfer
from skilltransfer.envs import make_env


def run(
    ref: str,
    registry: str | None,
    headings: int,
    seed: int,
    max_steps: int | None = None,
    offset_deg: float = 0.0,
) -> dict:
    policy = skilltransfer.load_policy(ref, registry, seed=seed)
    env = make_env(policy.task, seed=seed)
    task, physics = env.unwrapped.task, env.unwrapped.physics
    returns, ends, distances, lengths, starts = [], [], [], [], []
    for k in range(headings):
        starts.append(offset_deg + 360.0 * k / headings)
        task.start_yaw = math.radians(starts[-1])
        timestep, total, steps = env.reset(), 0.0, 0
        path = [physics.torso_xy()]
        while not timestep.last() and (max_steps is None or steps < max_steps):
            timestep = env.step(policy.act(timestep.observation, deterministic=True))
            total, steps = total + float(timestep.reward), steps + 1
            path.append(physics.torso_xy())
        xy = np.asarray(path)
        returns.append(total)
        ends.append(xy[-1].round(3).tolist())
        distances.append(float(np.linalg.norm(xy[-1] - xy[0])))
        lengths.append(float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()))
        print(f"heading {starts[-1]:5.1f} deg: {distances[-1]:.2f} m, return {total:.0f}")
    return {
        "checkpoint": ref,
        "task": policy.task,
        "seed": seed,
        "deterministic": True,
        "episodes": headings,
        "start_headings_deg": starts,
        "returns": returns,
        "final_positions": ends,
        "displacements": distances,
        "path_lengths": lengths,
        "displacement_mean": float(np.mean(distances)),
    }


def by_start_quadrant(summary: dict) -> list[float]:
    """Mean distance over the episodes whose start heading lies in each quadrant."""
    quadrant = (np.asarray(summary["start_headings_deg"]) % 360 // 90).astype(int)
    distances = np.asarray(summary["displacements"])
    return [float(distances[quadrant == q].mean()) for q in range(4)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ref")
    parser.add_argument("--registry")
    parser.add_argument("--headings", type=int, default=24)
    parser.add_argument("--offset", type=float, default=0.0, help="first start heading (deg)")
    parser.add_argument("--seed", type=int, default=300)
    parser.add_argument("--max-steps", type=int, help="cut each episode short (tests)")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    if args.headings < 4 or args.headings % 4:
        parser.error("--headings must be a positive multiple of 4 (every quadrant alike)")
    summary = run(args.ref, args.registry, args.headings, args.seed, args.max_steps, args.offset)
    summary["distance_by_start_quadrant"] = by_start_quadrant(summary)
    print(
        f"{args.ref}: {summary['displacement_mean']:.2f} m on average; by start quadrant "
        + ", ".join(f"{d:.2f}" for d in summary["distance_by_start_quadrant"])
        + " m"
    )
    if args.out:
        args.out.write_text(json.dumps(summary, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

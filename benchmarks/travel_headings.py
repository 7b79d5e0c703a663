"""How far a quadruped skill travels from evenly spread start headings (issue 24, travel).

    python benchmarks/travel_headings.py REF [--registry DIR] [--headings 24] [--offset 0]
        [--seed 300] [--out summary.json] [--figure paths.png]

A skill that walks wherever it faces ends in the directions its start headings point to, so on
20 random starts its ends per quadrant follow how those 20 headings fell (environment seed
200's put 1 of 20 in the first quadrant). Here episode k starts at heading OFFSET + k * 360 / N
degrees (the task's `start_yaw`; everything else as `skilltransfer evaluate seed=SEED
deterministic=true`), so every direction is asked for equally. It writes evaluate's summary
fields (`returns`, `final_positions`, `displacements`, `path_lengths`, which
benchmarks/travel.py reads) plus `start_headings_deg` and each episode's torso path (every 10th
step), prints, per quadrant of start headings, the mean distance travelled, and with `--figure`
draws the paths.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

import skilltransfer
from skilltransfer.envs import ObservationFlattener, make_env
from skilltransfer.episodes import run_episode
from skilltransfer.tasks.positions import tracker
from skilltransfer.workflows.evaluate import path_summary

PATH_EVERY = 10  # steps between the recorded points of a path (0.2 s)


def run(ref: str, registry: str | None, headings: int, seed: int, offset_deg: float = 0.0) -> dict:
    """Episode k from heading offset + k * 360 / headings: evaluate's loop and path summary."""
    policy = skilltransfer.load_policy(ref, registry, seed=seed)
    env = make_env(policy.task, seed=seed)
    flatten, tracked = ObservationFlattener(env.observation_spec()), tracker("quadruped")
    starts = [offset_deg + 360.0 * k / headings for k in range(headings)]
    results = []
    for start in starts:
        env.unwrapped.task.start_yaw = math.radians(start)
        results.append(
            run_episode(
                env,
                flatten,
                lambda o: policy.act(o, deterministic=True),
                track=lambda: tracked.position(env),
            )
        )
        print(f"heading {start:5.1f} deg: return {results[-1].return_:.0f}")
    paths = [np.stack(r.positions) for r in results]
    return {
        "checkpoint": ref,
        "task": policy.task,
        "seed": seed,
        "deterministic": True,
        "episodes": headings,
        "start_headings_deg": starts,
        "returns": [r.return_ for r in results],
        **path_summary(tracked.body, paths),
        "paths": [p[::PATH_EVERY].round(2).tolist() for p in paths],
    }


def by_start_quadrant(summary: dict) -> list[float]:
    """Mean distance over the episodes whose start heading lies in each quadrant."""
    quadrant = (np.asarray(summary["start_headings_deg"]) % 360 // 90).astype(int)
    distances = np.asarray(summary["displacements"])
    return [float(distances[quadrant == q].mean()) for q in range(4)]


def draw(summary: dict, path: Path) -> None:
    """The paths from the start, coloured by start heading, with 8 m marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 6))
    colours = plt.get_cmap("hsv")
    for heading, xy in zip(summary["start_headings_deg"], summary["paths"], strict=True):
        xy = np.asarray(xy)
        ax.plot(xy[:, 0], xy[:, 1], color=colours(heading / 360), lw=1)
        ax.plot(*xy[-1], "o", color=colours(heading / 360), ms=3)
    ax.add_patch(plt.Circle((0, 0), 8.0, fill=False, ls="--", color="grey"))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(
        f"{summary['checkpoint']}: {summary['episodes']} starts, colour = start heading\n"
        f"mean {summary['displacement_mean']:.1f} m from the start after 20 s (dashed: 8 m)"
    )
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ref")
    parser.add_argument("--registry")
    parser.add_argument("--headings", type=int, default=24)
    parser.add_argument("--offset", type=float, default=0.0, help="first start heading (deg)")
    parser.add_argument("--seed", type=int, default=300)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--figure", type=Path, help="draw the paths into this PNG")
    args = parser.parse_args(argv)
    if args.headings < 4 or args.headings % 4:
        parser.error("--headings must be a positive multiple of 4 (every quadrant alike)")
    summary = run(args.ref, args.registry, args.headings, args.seed, args.offset)
    summary["distance_by_start_quadrant"] = by_start_quadrant(summary)
    print(
        f"{args.ref}: {summary['displacement_mean']:.2f} m on average; by start quadrant "
        + ", ".join(f"{d:.2f}" for d in summary["distance_by_start_quadrant"])
        + " m"
    )
    if args.out:
        args.out.write_text(json.dumps(summary, indent=1) + "\n")
    if args.figure:
        draw(summary, args.figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""When a quadruped skill travels within its episode: speed, speed away from the start and
heading, per quarter of fresh deterministic episodes of quadruped_walk_away.

    python benchmarks/travel_segments.py REF [--registry DIR] [--episodes N] [--seed S]
        [--seen-radius R] [--out F]

benchmarks/travel.py says how far a skill ends from its start; this says when it got there.
Per quarter (5 s) of each episode: the mean distance from the start, the torso's horizontal
speed, its velocity along the direction away from the start (what quadruped_walk_away pays,
saturating at 0.5 m/s) and the cosine between the torso's heading (its x axis) and that
direction. A skill that stops gaining distance keeps some speed while the speed away falls;
the cosine says where the torso points, which need not be where a quadruped's gait goes.
REF is what `--from` takes: any quadruped-family skill (trot_away's start and dynamics are
walk_away's, so its skills are measured on the same episodes). With --seen-radius R the
policy observes its `position` pulled back onto the circle of radius R whenever it is farther
out (the direction kept, so "away" is unchanged): a diagnostic of whether the skill fails far
from the start because it sees positions that its training rarely reached.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

import skilltransfer

QUARTERS = 4


def seen(observation: dict[str, np.ndarray], radius: float | None) -> dict[str, np.ndarray]:
    """`observation` with its `position` no farther than `radius` from the start."""
    if radius is None:
        return observation
    position = observation["position"]
    distance = float(np.linalg.norm(position))
    scale = min(1.0, radius / distance) if distance > 0 else 1.0
    return {**observation, "position": position * scale}


def segments(
    ref: str, registry: str | None, episodes: int, seed: int, seen_radius: float | None = None
) -> list[dict[str, float]]:
    """One row per quarter of the episode, each figure averaged over its steps and episodes."""
    policy = skilltransfer.load_policy(ref, registry=registry)
    env = skilltransfer.make_env("quadruped_walk_away", seed=seed)
    physics = env.physics
    steps: list[list[tuple[float, float, float, float]]] = []
    for _ in range(episodes):
        timestep, rows = env.reset(), []
        while not timestep.last():
            timestep = env.step(
                policy.act(seen(timestep.observation, seen_radius), deterministic=True)
            )
            velocity, away = physics.world_velocity()[:2], physics.away()  # what the task pays
            distance = float(np.linalg.norm(physics.torso_xy()))
            heading = physics.heading() / max(float(np.linalg.norm(physics.heading())), 1e-9)
            rows.append(
                (distance, float(np.linalg.norm(velocity)), float(velocity @ away), heading @ away)
            )
        steps.append(rows)
    return quarters(np.asarray(steps))


FIELDS = ("distance_m", "speed_m_s", "speed_away_m_s", "cos_heading_away")


def quarters(table: np.ndarray) -> list[dict[str, float]]:
    """Rows of `table` (episodes x steps x FIELDS) averaged over each quarter of the steps."""
    out: list[dict[str, float]] = []
    for quarter in np.array_split(np.arange(table.shape[1]), QUARTERS):
        means = table[:, quarter].mean(axis=(0, 1))
        out.append({"quarter": len(out) + 1, **dict(zip(FIELDS, map(float, means)))})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ref")
    parser.add_argument("--registry", default=None)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--seen-radius", type=float, default=None, help="see above (m)")
    parser.add_argument("--out", default=None, help="also write the rows here as JSON")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rows = segments(args.ref, args.registry, args.episodes, args.seed, args.seen_radius)
    for row in rows:
        print(
            f"quarter {row['quarter']}: distance {row['distance_m']:.2f} m, speed "
            f"{row['speed_m_s']:.2f} m/s, away {row['speed_away_m_s']:+.2f} m/s, "
            f"cos(heading, away) {row['cos_heading_away']:+.2f}"
        )
    if args.out:
        with open(args.out, "w") as f:
            json.dump(
                {
                    "ref": args.ref,
                    "episodes": args.episodes,
                    "seed": args.seed,
                    "seen_radius": args.seen_radius,
                    "rows": rows,
                },
                f,
                indent=1,
            )


if __name__ == "__main__":
    main()

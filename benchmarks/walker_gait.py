"""What a walker policy does, in the walker reward's own terms: torso height, forward speed and
uprightness averaged over fresh deterministic episodes of walker_walk.

    python benchmarks/walker_gait.py REF [REF ...] [--registry DIR] [--episodes N] [--seed S]

walker_walk pays stand * (5 * move + 1) / 6, where stand needs the torso at 1.2 m or more and
move a forward speed of 1 m/s: a policy that scores ~250 while moving fast is moving low (a
crawl), one at ~170 stands still. REF is what `--from` takes.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

import skilltransfer


def gait(ref: str, registry: str | None, episodes: int, seed: int) -> dict[str, float]:
    policy = skilltransfer.load_policy(ref, registry=registry)
    env = skilltransfer.make_env("walker_walk", seed=seed)
    physics = env.physics
    returns, height, speed, upright = [], [], [], []
    for _ in range(episodes):
        timestep, total = env.reset(), 0.0
        while not timestep.last():
            timestep = env.step(policy.act(timestep.observation, deterministic=True))
            total += timestep.reward
            height.append(physics.torso_height())
            speed.append(physics.horizontal_velocity())
            upright.append(physics.torso_upright())
        returns.append(total)
    return {
        "return": float(np.mean(returns)),
        "torso_height_m": float(np.mean(height)),
        "speed_m_s": float(np.mean(speed)),
        "upright": float(np.mean(upright)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("refs", nargs="+")
    parser.add_argument("--registry", default=None)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1000)
    args = parser.parse_args()
    torch.set_num_threads(1)
    for ref in args.refs:
        row = gait(ref, args.registry, args.episodes, args.seed)
        print(
            f"{ref}: return {row['return']:.0f}, torso {row['torso_height_m']:.2f} m, "
            f"speed {row['speed_m_s']:.2f} m/s, upright {row['upright']:.2f}"
        )


if __name__ == "__main__":
    main()

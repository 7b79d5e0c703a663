"""Train a small multigoal skill, load it as a Policy and act with it: the Python API end to end.

    python examples/use_a_skill.py                 # 3,000 steps, ~30 s on 2 free cores
    python examples/use_a_skill.py --steps 300     # a quick check

Everything goes to a fresh folder (a temporary one unless --workdir is given), with its own
registry, so the user's ./checkpoints stays untouched.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import skilltransfer
from skilltransfer.errors import UserError


def dm_env_episode(policy: skilltransfer.Policy, seed: int) -> float:
    """One episode in the dm_env loop: the policy reads the dict observation as it comes."""
    env = skilltransfer.make_env(policy.task, seed=seed)
    timestep, total = env.reset(), 0.0
    while not timestep.last():
        timestep = env.step(policy.act(timestep.observation))
        total += timestep.reward
    return total


def gym_episode(policy: skilltransfer.Policy, seed: int) -> float:
    """The same episode through Gymnasium (flat float32 observations)."""
    env = skilltransfer.make_gym_env(policy.task, seed=seed)
    observation, _ = env.reset()
    total, done = 0.0, False
    while not done:
        observation, reward, terminated, truncated, _ = env.step(policy.act(observation))
        total, done = total + reward, terminated or truncated
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="env steps of pretraining")
    parser.add_argument("--workdir", type=Path, help="where runs and the registry go")
    args = parser.parse_args()
    workdir = args.workdir or Path(tempfile.mkdtemp(prefix="skilltransfer-example-"))
    registry = workdir / "checkpoints"

    # 1. Train: the same code path as `skilltransfer pretrain task=multigoal steps=...`.
    checkpoint = skilltransfer.pretrain(
        "multigoal",
        steps=args.steps,
        name="example",
        registry=registry,
        run_dir=workdir / "pretrain",
        config={"train.min_replay": min(1000, args.steps // 2), "eval.interval": args.steps},
    )
    print(f"trained {checkpoint.ref}: {args.steps} env steps, run folder {workdir / 'pretrain'}")

    # 2. Load it as a policy; seed 0 gives the noise `skilltransfer evaluate seed=0` uses.
    policy = skilltransfer.load_policy(checkpoint.ref, registry=registry, seed=0)
    print(policy, "| last training evaluation:", policy.metadata["eval_returns"][-1]["return_mean"])

    # 3. Act: dict observations, flat vectors and deterministic actions all work.
    timestep = skilltransfer.make_env(policy.task, seed=0).reset()
    action = policy.act(timestep.observation, deterministic=True)
    flat = np.concatenate([timestep.observation[k].ravel() for k in policy.observation_spec])
    assert np.array_equal(action, policy.act(flat, deterministic=True))
    print(f"deterministic action at {timestep.observation['position'].round(3)}: {action.round(3)}")

    returns = [dm_env_episode(policy, seed=0) for _ in range(3)]
    print("dm_env returns:", [round(r, 2) for r in returns])
    try:
        policy = skilltransfer.load_policy(checkpoint.ref, registry=registry, seed=0)
        print("gymnasium return:", round(gym_episode(policy, seed=0), 2))
    except UserError as error:  # gymnasium is the optional [gym] extra
        print(f"gymnasium loop skipped: {error}")


if __name__ == "__main__":
    main()

"""The multigoal composition measurements of plan.md: parts and composites, 100 episodes each.

    PYTHONPATH=. python docs/results/compose/run.py --registry runs/compose-reg --seeds 0 1 2

Needs the parts right-sS, up-sS, x5-sS, y5-sS of plan.md in the registry; composes
or-sS / and-sS there (once), runs 100 stochastic episodes of every part and composite from the
same start states (environment seed S, policy seed S), and writes results.json and, for the
first seed, one trajectory figure per policy, beside this file. Where the registry also holds
rightup-sS / corner-sS (trained on the evaluation task itself), they are measured too.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from skilltransfer.envs import ObservationFlattener, make_env
from skilltransfer.errors import UserError
from skilltransfer.policy import load_policy
from skilltransfer.registry import Registry
from skilltransfer.workflows import compose

HERE = Path(__file__).parent
EPISODES = 100
# Not in plan.md (added after seed 0's first look): a skill trained on the evaluation task
# itself, 10k steps at the same defaults, evaluated where it exists; what training would get.
REFERENCES = {"or": "rightup", "and": "corner"}
# arm -> (parts, mode, evaluation task)
ARMS = {
    "or": (("right", "up"), "or", "multigoal_right_up"),
    "and": (("x5", "y5"), "and", "multigoal_corner"),
}


def episode_ends(
    ref: str, registry: Registry, task: str, seed: int, deterministic: bool
) -> list[np.ndarray]:
    """The (T, 2) path of each of EPISODES episodes."""
    policy = load_policy(ref, registry, seed=seed)
    env = make_env(task, seed=seed)
    flatten = ObservationFlattener(env.observation_spec())
    paths = []
    for _ in range(EPISODES):
        timestep = env.reset()
        path = [timestep.observation["position"].copy()]
        while not timestep.last():
            action = policy.act(flatten(timestep.observation), deterministic=deterministic)
            timestep = env.step(action)
            path.append(timestep.observation["position"].copy())
        paths.append(np.stack(path))
    return paths


def outcome(arm: str, task: str, paths: list[np.ndarray]) -> dict:
    env = make_env(task).unwrapped
    ends = [path[-1] for path in paths]
    if arm == "or":
        reached = [env.goal_index(end) for end in ends]
        goals = [str(tuple(g)) for g in env.paying_goals.tolist()]
        return {goal: sum(r == i for r in reached) for i, goal in enumerate(goals)}
    # each line's own band too: how well the parts do what they were trained for
    x_band = sum(abs(end[0] - env.target) < env.goal_radius for end in ends)
    y_band = sum(abs(end[1] - env.target) < env.goal_radius for end in ends)
    overlap = sum(env.in_region(end) for end in ends)
    return {"overlap": int(overlap), "x_band": int(x_band), "y_band": int(y_band)}


def composite(registry: Registry, arm: str, seed: int) -> str:
    names, mode, task = ARMS[arm]
    name = f"{arm}-s{seed}"
    try:
        return registry.resolve(name).ref
    except UserError:
        parts = [f"{n}-s{seed}" for n in names]
        return compose.run(parts, mode=mode, name=name, task=task, registry=registry).ref


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--registry", required=True)
    parser.add_argument("--seeds", type=int, nargs="+", required=True)
    # not in plan.md: an exploratory second look, reported apart
    parser.add_argument("--deterministic", action="store_true")
    args = parser.parse_args()
    kind = "deterministic" if args.deterministic else "stochastic"
    torch.set_num_threads(1)
    registry = Registry(args.registry)
    results: dict = {}
    for seed in args.seeds:
        for arm, (names, _, task) in ARMS.items():
            refs = [registry.resolve(f"{n}-s{seed}").ref for n in names]
            refs.append(composite(registry, arm, seed))
            trained = f"{REFERENCES[arm]}-s{seed}"
            if any(c.name == trained for c in registry.list()):
                refs.append(registry.resolve(trained).ref)
            for ref in refs:
                paths = episode_ends(ref, registry, task, seed, args.deterministic)
                results.setdefault(arm, {}).setdefault(str(seed), {})[ref] = outcome(
                    arm, task, paths
                )
                print(seed, arm, ref, results[arm][str(seed)][ref], flush=True)
                if seed == args.seeds[0]:
                    figure(ref, task, paths, results[arm][str(seed)][ref], seed, kind)
    out = HERE / ("results.json" if kind == "stochastic" else f"results_{kind}.json")
    out.write_text(json.dumps(results, indent=2) + "\n")


def figure(
    ref: str, task: str, paths: list[np.ndarray], counts: dict, seed: int, kind: str
) -> None:
    from tasks.multigoal import plot_trajectories

    env = make_env(task).unwrapped
    title = f"{task}: {EPISODES} {kind} episodes of {ref} (seed {seed})\n{counts}"
    name = ref.split("@")[0].replace(f"-s{seed}", "")
    suffix = "" if kind == "stochastic" else f"_{kind}"
    plot_trajectories(
        paths,
        HERE / f"trajectories_{task}_{name}{suffix}.png",
        title,
        paying_goals=env.paying_goals.tolist(),
        goal_counts=list(counts.values()) if "overlap" not in counts else None,
        lines=getattr(env, "axes", None),
    )


if __name__ == "__main__":
    main()

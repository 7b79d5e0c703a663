"""The multigoal composition measurements of plan.md: every arm, 100 episodes each.

    PYTHONPATH=. python docs/results/compose/run.py --registry runs/compose-reg --seeds 0 1 2

Needs the parts right-sS, up-sS, x5-sS, y5-sS of plan.md in the registry; composes
or-sS / and-sS there (once), runs 100 stochastic episodes of every part and composite from the
same start states (environment seed S, policy seed S) and records where each episode ends and
its mean return. Where the registry holds the second amendment's trained arms (scratch on the
composite task: rightup-sS / corner-sS; fine-tuned from the composite: or-ft-sS / and-ft-sS),
they are measured too. The seeds given replace their entries in the output (results.json beside
this file unless --out), so seeds can be measured in separate calls; seed 0 also draws one
trajectory figure per policy. Then comparisons.json: the plan's four paired tests
over the seeds every arm of a comparison has.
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
from skilltransfer.report.stats import holm, sign_flip_test
from skilltransfer.workflows import compose

HERE = Path(__file__).parent
EPISODES = 100
FIGURE_SEED = 0  # plan.md: one trajectory figure per arm, seed 0
# arm -> (parts, mode, evaluation task)
ARMS = {
    "or": (("right", "up"), "or", "multigoal_right_up"),
    "and": (("x5", "y5"), "and", "multigoal_corner"),
}
# The trained arms of each composite (plan.md, second amendment), 10k steps each: from scratch
# on the composite's task, and fine-tuned from the composite itself.
SCRATCH = {"or": "rightup", "and": "corner"}
FINETUNED = {"or": "or-ft", "and": "and-ft"}
# The plan's four tests (Holm over them): (arm tested, against), by name without the seed.
COMPARISONS = [(arm, a, SCRATCH[arm]) for arm in ARMS for a in (arm, FINETUNED[arm])]


def run_episodes(
    ref: str,
    registry: Registry,
    task: str,
    seed: int,
    deterministic: bool,
    episodes: int = EPISODES,
) -> tuple[list[np.ndarray], list[float]]:
    """The (T, 2) `position` path and the undiscounted return of each episode.

    Environment and policy seeded with `seed`, so every policy of a seed starts from the same
    states (also used by locomotion.py).
    """
    policy = load_policy(ref, registry, seed=seed)
    env = make_env(task, seed=seed)
    flatten = ObservationFlattener(env.observation_spec())
    paths, returns = [], []
    for _ in range(episodes):
        timestep = env.reset()
        path, total = [timestep.observation["position"].copy()], 0.0
        while not timestep.last():
            action = policy.act(flatten(timestep.observation), deterministic=deterministic)
            timestep = env.step(action)
            path.append(timestep.observation["position"].copy())
            total += float(timestep.reward)
        paths.append(np.stack(path))
        returns.append(total)
    return paths, returns


def outcome(arm: str, task: str, paths: list[np.ndarray], returns: list[float]) -> dict:
    env = make_env(task).unwrapped
    ends = [path[-1] for path in paths]
    result: dict
    if arm == "or":
        reached = [env.goal_index(end) for end in ends]
        goals = [str(tuple(g)) for g in env.paying_goals.tolist()]
        result = {goal: sum(r == i for r in reached) for i, goal in enumerate(goals)}
    else:
        # each line's own band too: how well the parts do what they were trained for
        result = {
            "overlap": int(sum(env.in_region(end) for end in ends)),
            "x_band": int(sum(abs(end[0] - env.target) < env.goal_radius for end in ends)),
            "y_band": int(sum(abs(end[1] - env.target) < env.goal_radius for end in ends)),
        }
    result["mean_return"] = round(float(np.mean(returns)), 4)
    return result


def composite(registry: Registry, arm: str, seed: int) -> str:
    names, mode, task = ARMS[arm]
    name = f"{arm}-s{seed}"
    try:
        return registry.resolve(name).ref
    except UserError:
        parts = [f"{n}-s{seed}" for n in names]
        return compose.run(parts, mode=mode, name=name, task=task, registry=registry).ref


def measure(registry: Registry, seed: int, deterministic: bool, figures: bool) -> dict:
    """{arm: {ref: outcome}} for one seed: the parts, the composite, the trained arms."""
    kind = "deterministic" if deterministic else "stochastic"
    names = {c.name for c in registry.list()}
    results: dict = {}
    for arm, (parts, _, task) in ARMS.items():
        refs = [registry.resolve(f"{n}-s{seed}").ref for n in parts]
        refs.append(composite(registry, arm, seed))
        for trained in (SCRATCH[arm], FINETUNED[arm]):
            if f"{trained}-s{seed}" in names:
                refs.append(registry.resolve(f"{trained}-s{seed}").ref)
        for ref in refs:
            paths, returns = run_episodes(ref, registry, task, seed, deterministic)
            results.setdefault(arm, {})[ref] = outcome(arm, task, paths, returns)
            print(seed, arm, ref, results[arm][ref], flush=True)
            if figures:
                figure(ref, task, paths, results[arm][ref], seed, kind)
    return results


def by_name(per_seed: dict, name: str, seed: str) -> dict | None:
    """The outcome of checkpoint `name-sS` (any version) in one seed's entries, if measured."""
    found = [v for ref, v in per_seed.items() if ref.split("@")[0] == f"{name}-s{seed}"]
    return found[0] if found else None


def comparisons(results: dict) -> list[dict]:
    """The plan's four paired tests of the mean return, sign-flip over matched seeds, Holm."""
    rows = []
    for arm, a, b in COMPARISONS:
        seeds, diffs = [], []
        for seed, per_seed in sorted(results.get(arm, {}).items(), key=lambda kv: int(kv[0])):
            first, second = by_name(per_seed, a, seed), by_name(per_seed, b, seed)
            # a seed lacks a pair when an arm is not trained yet or was measured before returns were
            if first is None or second is None:
                continue
            if "mean_return" not in first or "mean_return" not in second:
                continue
            seeds.append(int(seed))
            diffs.append(first["mean_return"] - second["mean_return"])
        rows.append(
            paired_row(
                ARMS[arm][2], a, b, f"mean return, {EPISODES} stochastic episodes", seeds, diffs
            )
        )
    return with_holm(rows)


def paired_row(
    task: str, a: str, b: str, metric: str, seeds: list[int], diffs: list[float]
) -> dict:
    """One paired comparison (a - b by seed): the differences, their mean, the exact sign-flip
    p (also used by locomotion.py)."""
    test = sign_flip_test(diffs)
    return {
        "task": task,
        "a": a,
        "b": b,
        "metric": metric,
        "seeds": seeds,
        "differences": [round(d, 4) for d in diffs],
        "difference": round(float(np.mean(diffs)), 4) if diffs else None,
        "p": test["p"],
        "method": test["method"],
    }


def with_holm(rows: list[dict]) -> list[dict]:
    """`rows` with `p_holm`: Holm over every row given."""
    for row, adjusted in zip(rows, holm([row["p"] for row in rows]), strict=True):
        row["p_holm"] = adjusted
    return rows


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--registry", required=True)
    parser.add_argument("--seeds", type=int, nargs="+", required=True)
    # not in plan.md: an exploratory second look, reported apart
    parser.add_argument("--deterministic", action="store_true")
    parser.add_argument("--out", type=Path, help="results file (default: beside this script)")
    args = parser.parse_args()
    kind = "deterministic" if args.deterministic else "stochastic"
    out = args.out or HERE / ("results.json" if kind == "stochastic" else f"results_{kind}.json")
    torch.set_num_threads(1)
    registry = Registry(args.registry)
    results: dict = json.loads(out.read_text()) if out.exists() else {}
    for seed in args.seeds:
        measured = measure(registry, seed, args.deterministic, figures=seed == FIGURE_SEED)
        for arm, per_seed in measured.items():
            results.setdefault(arm, {})[str(seed)] = per_seed
    for arm in results:
        results[arm] = dict(sorted(results[arm].items(), key=lambda kv: int(kv[0])))
    out.write_text(json.dumps(results, indent=2) + "\n")
    if kind == "stochastic":
        (out.parent / "comparisons.json").write_text(
            json.dumps(comparisons(results), indent=2) + "\n"
        )


def figure(
    ref: str, task: str, paths: list[np.ndarray], counts: dict, seed: int, kind: str
) -> None:
    from tasks.multigoal import plot_trajectories

    env = make_env(task).unwrapped
    goal_counts = [v for k, v in counts.items() if k.startswith("(")]
    title = f"{task}: {EPISODES} {kind} episodes of {ref} (seed {seed})\n{counts}"
    name = ref.split("@")[0].replace(f"-s{seed}", "")
    suffix = "" if kind == "stochastic" else f"_{kind}"
    plot_trajectories(
        paths,
        HERE / f"trajectories_{task}_{name}{suffix}.png",
        title,
        paying_goals=env.paying_goals.tolist(),
        goal_counts=goal_counts or None,
        lines=getattr(env, "axes", None),
    )


if __name__ == "__main__":
    main()

"""`skilltransfer evaluate --from REF task=T [episodes=N] [seed=S] [deterministic=true]`.

Runs the checkpoint's policy, logs every episode to MCAP under `rollouts/`, and writes
`summary.json`; on multigoal tasks also the paper's figure (`trajectories.png`) and which goal
each episode reached.
"""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
from omegaconf import OmegaConf

from skilltransfer.agent.sql import SQLAgent, SQLConfig
from skilltransfer.config import load_config, save_config
from skilltransfer.envs import ObservationFlattener, make_env
from skilltransfer.episodes import run_episode
from skilltransfer.errors import UserError
from skilltransfer.provenance import provenance
from skilltransfer.registry import Registry
from skilltransfer.rollouts import RolloutLogger
from skilltransfer.workflows.checks import check_run_folder, load_agent_state
from skilltransfer.workflows.train import check_compatible, setup_torch, spec_metadata, split_from


def main(argv: list[str]) -> int:
    refs, overrides = split_from(argv)
    if len(refs) != 1:
        raise UserError("evaluate needs exactly one --from REF (NAME, NAME@vN or a path)")
    cfg, run_dir = load_config("evaluate", overrides)
    check_run_folder(run_dir)
    device = setup_torch(cfg)
    tensors, checkpoint = Registry(cfg.registry).load(refs[0])
    env = make_env(cfg.task, seed=cfg.seed)
    flatten = ObservationFlattener(env.observation_spec())
    check_compatible(checkpoint, spec_metadata(env, flatten), cfg.task)
    agent_cfg = SQLConfig.from_dict(checkpoint.metadata["config"]["agent"])
    act_dim = int(np.prod(env.action_spec().shape))
    agent = SQLAgent(flatten.dim, act_dim, agent_cfg, seed=cfg.seed, device=device)
    load_agent_state(agent, checkpoint, tensors, None, ("q", "q_target", "sampler"))
    save_config(cfg, run_dir)

    meta = {
        "task": cfg.task,
        "seed": int(cfg.seed),
        "checkpoint": checkpoint.ref,
        "config": OmegaConf.to_container(cfg, resolve=True),
        **provenance(),
    }
    recorder = RolloutLogger(run_dir / "rollouts", meta, env=env, render=cfg.rollouts.render)
    results = []
    try:
        for episode in range(cfg.episodes):
            results.append(
                run_episode(
                    env,
                    flatten,
                    lambda o: agent.act(o, deterministic=cfg.deterministic),
                    recorder,
                    episode=episode,
                    tag="eval",
                )
            )
    finally:
        recorder.close()

    returns = [r.return_ for r in results]
    summary = {
        "checkpoint": checkpoint.ref,
        "task": cfg.task,
        "seed": int(cfg.seed),
        "deterministic": bool(cfg.deterministic),
        "episodes": len(results),
        "return_mean": float(np.mean(returns)),
        "return_std": float(np.std(returns)),
        "returns": returns,
        "lengths": [r.length for r in results],
    }
    if cfg.task.startswith("multigoal"):
        summary.update(_multigoal_summary(env, results, run_dir, cfg.figure, checkpoint.ref))
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps({k: v for k, v in summary.items() if k not in ("returns", "lengths")}))
    print(f"rollouts and summary in {run_dir}")
    return 0


def _multigoal_summary(env, results, run_dir, figure: bool, ref: str) -> dict:
    """Which goal each episode ended at, and the trajectories figure."""
    task = env.unwrapped
    reached = [task.goal_index(r.observations[-1]) if r.terminal else None for r in results]
    counts = Counter(reached)
    by_goal = {str(tuple(g)): counts.get(i, 0) for i, g in enumerate(task.paying_goals.tolist())}
    out = {"goal_counts": by_goal, "at_goal": sum(v for v in by_goal.values())}
    if figure:
        from tasks.multigoal import plot_trajectories

        path = run_dir / "trajectories.png"
        plot_trajectories([np.stack(r.observations) for r in results], path, title=ref)
        out["figure"] = str(path)
    return out

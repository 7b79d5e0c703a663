"""`skilltransfer evaluate --from REF [task=T] [episodes=N] [seed=S] [deterministic=true] [--json]`.

Runs the checkpoint's policy (on its own task unless `task=` names another of its family), logs
every episode to MCAP under `rollouts/`, and writes `summary.json` and `run.json`; on multigoal
tasks also the paper's figure (`trajectories.png`) and which goal each episode reached; on the
families whose physics defines where the body is (tasks/positions.py: the cheetah's and walker's
distance along the track, the quadruped torso's and the multigoal point's x-y) where each
episode ended, how far it got from its start, the length of its path and, on goal tasks, how
close it came to the goal; with `video=true` an mp4 of the episodes (`video.mp4`). stdout is a
short text summary, or with `--json` the summary as one JSON object and nothing else.
"""

from __future__ import annotations

import contextlib
import sys
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from skilltransfer import jsontext
from skilltransfer.acting import load_acting_agent
from skilltransfer.config import load_config, save_config
from skilltransfer.envs import ObservationFlattener, make_env, task_info
from skilltransfer.episodes import run_episode
from skilltransfer.errors import UserError
from skilltransfer.provenance import provenance
from skilltransfer.registry import Checkpoint, Registry
from skilltransfer.rollouts import RolloutLogger
from skilltransfer.rollouts.video import (
    VIDEO_SIZE,
    FilmedEnv,
    Mp4Writer,
    check_rendering,
    video_fps,
)
from skilltransfer.tasks.positions import tracker
from skilltransfer.workflows.arguments import override_keys, override_value, split_from
from skilltransfer.workflows.run_folder import check_run_folder, write_json
from skilltransfer.workflows.signals import StopSignals
from skilltransfer.workflows.skill_agent import evaluated_settings_line
from skilltransfer.workflows.specs import check_compatible, spec_metadata
from skilltransfer.workflows.torch_setup import setup_torch


def main(argv: list[str]) -> int:
    as_json = "--json" in argv
    ref, cfg, run_dir = _compose([arg for arg in argv if arg != "--json"])
    check_run_folder(run_dir)
    device = setup_torch(cfg)
    agent, checkpoint = load_acting_agent(Registry(cfg.registry), ref, seed=cfg.seed, device=device)
    env = make_env(cfg.task, seed=cfg.seed)
    flatten = ObservationFlattener(env.observation_spec())
    check_compatible(checkpoint, spec_metadata(env, flatten), cfg.task)
    save_config(cfg, run_dir)

    meta = {
        "task": cfg.task,
        "seed": int(cfg.seed),
        "checkpoint": checkpoint.ref,
        "config": OmegaConf.to_container(cfg, resolve=True),
        **provenance(),
    }
    run_info = {
        "command": "evaluate",
        "task": cfg.task,
        "seed": int(cfg.seed),
        "checkpoint": checkpoint.ref,
        "config": meta["config"],
        "provenance": provenance(),
    }
    write_json(run_dir / "run.json", run_info)
    if cfg.video:
        check_rendering(env)  # no GL backend: one line now, not after the episodes
    recorder = RolloutLogger(run_dir / "rollouts", meta, env=env, render=cfg.rollouts.render)
    tracked = tracker(task_info(cfg.task).family)  # None: the task defines no planar position
    results, video = _episodes(cfg, run_dir, env, flatten, agent, recorder, tracked)
    summary = _summary(cfg, checkpoint, env, results, run_dir, tracked, video)
    write_json(run_dir / "summary.json", summary)
    write_json(run_dir / "run.json", {**run_info, "summary": summary})
    if as_json:
        print(jsontext.dumps(summary, indent=None))
    else:
        _print_summary(summary, checkpoint, run_dir)
    return 0


def _compose(argv: list[str]) -> tuple[str, DictConfig, Path]:
    """The one --from REF, and the config: on the checkpoint's own task unless `task=` is given
    (the one task its specs surely fit)."""
    refs, overrides = split_from(argv)
    if len(refs) != 1:
        raise UserError("evaluate needs exactly one --from REF (NAME, NAME@vN or a path)")
    if "task" not in override_keys(overrides):
        registry = override_value(overrides, "registry")
        task = Registry(registry or None).resolve(refs[0]).metadata["task"]
        overrides = [f"task={task}", *overrides]
    cfg, run_dir = load_config("evaluate", overrides)
    return refs[0], cfg, run_dir


def _episodes(cfg, run_dir: Path, env, flatten, agent, recorder, tracked) -> tuple[list, Any]:
    """`cfg.episodes` episodes, logged to `recorder` (and filmed with video=true: the mp4
    writer is returned, else None); a stop signal ends the command between episodes."""
    track = (lambda: tracked.position(env)) if tracked is not None else None
    results = []
    video = None
    with contextlib.ExitStack() as stack:
        stop = stack.enter_context(StopSignals())
        stack.callback(recorder.close)
        stepped = env
        if cfg.video:
            video = stack.enter_context(
                Mp4Writer(run_dir / "video.mp4", *VIDEO_SIZE, video_fps(env))
            )
            stepped = FilmedEnv(env, video, *VIDEO_SIZE)
        for episode in range(cfg.episodes):
            if stop.received:  # honoured between episodes, within one episode's time
                print(
                    f"{stop.received} after {episode} of {cfg.episodes} episodes: their "
                    f"rollouts are in {run_dir}; no summary written (run again to evaluate)",
                    file=sys.stderr,
                )
                raise KeyboardInterrupt
            results.append(
                run_episode(
                    stepped,
                    flatten,
                    lambda o: agent.act(o, deterministic=cfg.deterministic),
                    recorder,
                    episode=episode,
                    tag="eval",
                    track=track,
                )
            )
    return results, video


def _summary(
    cfg, checkpoint: Checkpoint, env, results: list, run_dir: Path, tracked, video
) -> dict:
    """summary.json: the returns, the video, and what the task's family adds (goals, paths,
    the figure)."""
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
    if video is not None:
        summary["video"] = {"path": str(video.path), "frames": video.frames}
    if cfg.task.startswith("multigoal"):
        summary.update(_multigoal_summary(env, results))
        if cfg.figure:
            summary["figure"] = _trajectories_figure(
                env, results, summary, run_dir, cfg.deterministic
            )
    if tracked is not None:
        goal = getattr(getattr(env, "task", None), "layout", None)
        paths = [np.stack(r.positions) for r in results]
        summary.update(path_summary(tracked.body, paths, goal))
    return summary


def _print_summary(summary: dict, checkpoint: Checkpoint, run_dir: Path) -> None:
    """The text summary on stdout (`--json` prints the summary itself instead)."""
    kind = "deterministic" if summary["deterministic"] else "stochastic"
    print(
        f"{checkpoint.ref} on {summary['task']} (seed {summary['seed']}, {kind}): return "
        f"{summary['return_mean']:.4g} +- {summary['return_std']:.3g} over "
        f"{summary['episodes']} episodes"
    )
    print(evaluated_settings_line(checkpoint))
    if "goal_counts" in summary:
        counts = ", ".join(f"{goal} {n}" for goal, n in summary["goal_counts"].items())
        print(f"episodes ending at each paying goal: {counts}")
    if "displacement_mean" in summary:
        line = (
            f"{summary['path_body']} {summary['displacement_mean']:.3g} m from its start at the "
            f"end, along a path of {summary['path_length_mean']:.3g} m (means)"
        )
        if "goal_distance_final_mean" in summary:
            line += (
                f"; {summary['goal_distance_final_mean']:.3g} m from the goal at the end, "
                f"{summary['goal_distance_min_mean']:.3g} m at the closest (means)"
            )
        print(line)
    if "figure" in summary:
        print(f"figure: {summary['figure']}")
    if "video" in summary:
        print(f"video: {summary['video']['path']} ({summary['video']['frames']} frames)")
    print(f"rollouts, summary.json and run.json in {run_dir}")


def _multigoal_summary(env, results) -> dict:
    """Which paying goal each episode ended at (counts per goal, in the task's order)."""
    task = env.unwrapped
    reached = [task.goal_index(r.observations[-1]) if r.terminal else None for r in results]
    counts = Counter(reached)
    by_goal = {str(tuple(g)): counts.get(i, 0) for i, g in enumerate(task.paying_goals.tolist())}
    return {"goal_counts": by_goal, "at_goal": sum(v for v in by_goal.values())}


def path_summary(body: str, paths: list[np.ndarray], goal=None) -> dict:
    """Where the tracked body went (m, from the physics: tasks/positions.py): each episode's end,
    distance from its start and path length and, on a goal task (`task.layout`), its distance
    to the goal at the end and at the closest."""
    summary: dict = {
        "path_body": body,
        "final_positions": [path[-1].round(3).tolist() for path in paths],
        "displacements": [float(np.linalg.norm(p[-1] - p[0])) for p in paths],
        # Far longer than the displacement: rocking or circling, not travelling.
        "path_lengths": [float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) for p in paths],
    }
    summary["displacement_mean"] = float(np.mean(summary["displacements"]))
    summary["path_length_mean"] = float(np.mean(summary["path_lengths"]))
    if goal is not None:
        to_goal = [np.linalg.norm(path - np.asarray(goal.goal), axis=1) for path in paths]
        summary["goal"] = list(goal.goal)
        summary["goal_distances_final"] = [float(d[-1]) for d in to_goal]
        summary["goal_distances_min"] = [float(d.min()) for d in to_goal]
        summary["goal_distance_final_mean"] = float(np.mean(summary["goal_distances_final"]))
        summary["goal_distance_min_mean"] = float(np.mean(summary["goal_distances_min"]))
    return summary


def _trajectories_figure(env, results, summary: dict, run_dir, deterministic: bool) -> str:
    """The paper's figure, titled with what it shows: task, checkpoint, episodes, outcome."""
    from skilltransfer.tasks.multigoal import plot_trajectories

    kind = "deterministic" if deterministic else "stochastic"
    episodes = len(results)
    title = (
        f"{summary['task']}: {episodes} {kind} episodes of {summary['checkpoint']} "
        f"(seed {summary['seed']})\n{summary['at_goal']} of {episodes} ended at a goal, "
        f"mean return {summary['return_mean']:.4g}"
    )
    path = run_dir / "trajectories.png"
    plot_trajectories(
        [np.stack(r.observations) for r in results],
        path,
        title,
        paying_goals=env.unwrapped.paying_goals.tolist(),
        goal_counts=list(summary["goal_counts"].values()),
    )
    return str(path)

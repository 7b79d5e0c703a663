"""`evaluate` on the quadruped family: where the torso went, and how close it came to the goal."""

import json
from pathlib import Path

import numpy as np
import pytest

from skilltransfer.cli import main
from skilltransfer.envs import ObservationFlattener, make_env
from skilltransfer.episodes import EpisodeResult
from skilltransfer.workflows.evaluate import _path_summary

SKILL = Path(__file__).resolve().parent.parent / "checkpoints" / "quadruped-run-any" / "v1"


def _episode(flatten: ObservationFlattener, env, path: list[tuple[float, float]]):
    """An episode whose observations are the env's first one with the torso moved along path."""
    first = env.reset().observation
    observations = []
    for xy in path:
        obs = dict(first, position=np.asarray(xy))
        observations.append(flatten(obs))
    return EpisodeResult(0.0, len(path) - 1, False, observations)


def test_path_summary_measures_displacement_and_goal_distances():
    env = make_env("quadruped_goal_wall")
    flatten = ObservationFlattener(env.observation_spec())
    # Toward the wall's edge and back a little: closest at (5, 3), which is 3.6 m from (7, 0).
    episodes = [
        _episode(flatten, env, [(0, 0), (2, 2), (5, 3), (4, 3)]),
        _episode(flatten, env, [(0, 0), (0, 0)]),
    ]
    summary = _path_summary(env, flatten, episodes)
    assert summary["goal"] == [7.0, 0.0]
    assert summary["final_positions"] == [[4.0, 3.0], [0.0, 0.0]]
    np.testing.assert_allclose(summary["displacements"], [5.0, 0.0], atol=1e-6)
    path = np.hypot(2, 2) + np.hypot(3, 1) + 1.0
    np.testing.assert_allclose(summary["path_lengths"], [path, 0.0], atol=1e-6)
    np.testing.assert_allclose(summary["goal_distances_final"], [np.hypot(3, 3), 7.0], atol=1e-6)
    np.testing.assert_allclose(summary["goal_distances_min"], [np.hypot(2, 3), 7.0], atol=1e-6)
    assert summary["goal_distance_min_mean"] == pytest.approx((np.hypot(2, 3) + 7.0) / 2)


def test_path_summary_has_no_goal_on_a_broad_task():
    env = make_env("quadruped_run_any")
    flatten = ObservationFlattener(env.observation_spec())
    summary = _path_summary(env, flatten, [_episode(flatten, env, [(1, 1), (4, 5)])])
    assert summary["displacements"] == pytest.approx([5.0])
    assert "goal" not in summary and "goal_distances_min" not in summary


def test_evaluate_reports_the_torso_path_on_a_goal_task(workdir, capsys):
    argv = ["evaluate", "--from", str(SKILL), "task=quadruped_goal_wall", "episodes=1"]
    assert main([*argv, "hydra.run.dir=ev", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    end = np.asarray(summary["final_positions"][0])
    # Distances and end position come from the same observed path, so they must agree.
    assert summary["goal_distances_final"][0] == pytest.approx(np.hypot(*(end - [7, 0])), abs=1e-2)
    assert summary["goal_distances_min"][0] <= summary["goal_distances_final"][0] + 1e-9
    assert summary["displacements"][0] == pytest.approx(np.hypot(*end), abs=1e-2)  # from (0, 0)
    on_disk = json.loads((workdir / "ev" / "summary.json").read_text())
    assert on_disk["goal_distances_min"] == summary["goal_distances_min"]

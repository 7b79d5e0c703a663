"""`evaluate`'s path summary: where the body went, from the physics, on each family that has one,
and how close it came to the goal."""

import json
from pathlib import Path

import numpy as np
import pytest

from skilltransfer.cli import main
from skilltransfer.envs import ObservationFlattener, make_env, task_info
from skilltransfer.episodes import run_episode
from skilltransfer.tasks.positions import tracker
from skilltransfer.workflows.evaluate import path_summary

SKILL = Path(__file__).resolve().parent.parent / "checkpoints" / "quadruped-run-any" / "v1"


def _paths(*points: list[tuple[float, float]]) -> list[np.ndarray]:
    return [np.asarray(p, dtype=float) for p in points]


def test_path_summary_measures_displacement_and_goal_distances():
    env = make_env("quadruped_goal_wall")
    # Toward the wall's edge and back a little: closest at (5, 3), which is 3.6 m from (7, 0).
    paths = _paths([(0, 0), (2, 2), (5, 3), (4, 3)], [(0, 0), (0, 0)])
    summary = path_summary("torso", paths, env.task.layout)
    assert summary["goal"] == [7.0, 0.0] and summary["path_body"] == "torso"
    assert summary["final_positions"] == [[4.0, 3.0], [0.0, 0.0]]
    np.testing.assert_allclose(summary["displacements"], [5.0, 0.0], atol=1e-6)
    path = np.hypot(2, 2) + np.hypot(3, 1) + 1.0
    np.testing.assert_allclose(summary["path_lengths"], [path, 0.0], atol=1e-6)
    np.testing.assert_allclose(summary["goal_distances_final"], [np.hypot(3, 3), 7.0], atol=1e-6)
    np.testing.assert_allclose(summary["goal_distances_min"], [np.hypot(2, 3), 7.0], atol=1e-6)
    assert summary["goal_distance_min_mean"] == pytest.approx((np.hypot(2, 3) + 7.0) / 2)


def test_path_summary_has_no_goal_on_a_broad_task():
    summary = path_summary("torso", _paths([(1, 1), (4, 5)]))
    assert summary["displacements"] == pytest.approx([5.0])
    assert "goal" not in summary and "goal_distances_min" not in summary


# family -> (a task of it, the word for what moves, where it is read another way than
# skilltransfer.tasks.positions does: the world position of the body itself)
FAMILIES = {
    "cheetah": ("cheetah_run", "torso", lambda env: env.physics.named.data.xpos["torso"][:1]),
    "walker": ("walker_walk", "torso", lambda env: env.physics.named.data.xpos["torso"][:1]),
    "quadruped": (
        "quadruped_run_any",
        "torso",
        lambda env: env.physics.named.data.xpos["torso"][:2],
    ),
    "multigoal": ("multigoal", "point", lambda env: env.unwrapped._position),
}


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_the_distance_travelled_is_the_physics_one(family):
    task, body, where = FAMILIES[family]
    env = make_env(task, seed=0)
    flatten = ObservationFlattener(env.observation_spec())
    tracked = tracker(task_info(task).family)
    assert tracked is not None and tracked.body == body
    seen: list[np.ndarray] = []  # read independently, before each action and at the end
    rng = np.random.default_rng(0)

    def policy(obs):
        seen.append(np.array(where(env), dtype=float))
        return rng.uniform(-1, 1, env.action_spec().shape)

    result = run_episode(env, flatten, policy, track=lambda: tracked.position(env))
    seen.append(np.array(where(env), dtype=float))
    summary = path_summary(body, [np.stack(result.positions)])
    # offsets between a root joint and its body cancel in a displacement
    assert summary["displacements"][0] == pytest.approx(
        np.linalg.norm(seen[-1] - seen[0]), abs=1e-6
    )
    steps = np.linalg.norm(np.diff(np.stack(seen), axis=0), axis=1).sum()
    assert summary["path_lengths"][0] == pytest.approx(steps, rel=1e-6, abs=1e-9)
    assert summary["displacements"][0] > 0  # it did move: a random policy is enough


def test_no_path_summary_where_the_task_defines_no_planar_position():
    assert tracker(task_info("cartpole_swingup").family) is None


def test_evaluate_reports_the_torso_path_on_a_goal_task(workdir, capsys):
    argv = ["evaluate", "--from", str(SKILL), "task=quadruped_goal_wall", "episodes=1"]
    assert main([*argv, "hydra.run.dir=ev", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["path_body"] == "torso"
    end = np.asarray(summary["final_positions"][0])
    # Distances and end position come from the same observed path, so they must agree.
    assert summary["goal_distances_final"][0] == pytest.approx(np.hypot(*(end - [7, 0])), abs=1e-2)
    assert summary["goal_distances_min"][0] <= summary["goal_distances_final"][0] + 1e-9
    assert summary["displacements"][0] == pytest.approx(np.hypot(*end), abs=1e-2)  # from (0, 0)
    on_disk = json.loads((workdir / "ev" / "summary.json").read_text())
    assert on_disk["goal_distances_min"] == summary["goal_distances_min"]


def test_evaluate_on_multigoal_says_point(pretrained, capsys):
    capsys.readouterr()
    assert main(["evaluate", "--from", "base", "episodes=2", "hydra.run.dir=ev"]) == 0
    out = capsys.readouterr().out
    assert "point " in out and "m from its start at the end" in out and "torso" not in out
    summary = json.loads((pretrained / "ev" / "summary.json").read_text())
    assert summary["path_body"] == "point" and len(summary["displacements"]) == 2

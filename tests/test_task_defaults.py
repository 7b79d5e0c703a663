"""conf/task_defaults/: each family's measured defaults reach its tasks, under the overrides."""

from __future__ import annotations

import pytest

from skilltransfer.config import load_config


@pytest.mark.parametrize(
    "task, scale",
    [
        ("cheetah_run", 30.0),
        ("walker_walk", 100.0),
        ("quadruped_goal_wall", 300.0),
        ("quadruped_run_any", 300.0),
        ("quadruped_walk_away", 300.0),
        ("quadruped_walk", 300.0),  # family quadruped_move layers the quadruped file
        ("multigoal", 0.1),
        ("swimmer_swimmer6", 30.0),  # no file for swimmer: the agent's own default
    ],
)
def test_family_defaults_set_the_reward_scale(task, scale):
    cfg, _ = load_config("pretrain", [f"task={task}"])
    assert cfg.agent.reward_scale == scale


def test_the_command_line_wins_over_family_defaults():
    cfg, _ = load_config("pretrain", ["task=quadruped_walk", "agent.reward_scale=7"])
    assert cfg.agent.reward_scale == 7.0

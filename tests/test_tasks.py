"""The custom tasks' rewards at hand-set physics states, the maze walls, and the listing.

States are set inside `physics.reset_context()`, which starts from the model's rest pose at
zero velocity and, on exit, recomputes positions, sensors and everything a reward reads; so
each test checks the formula its task's docstring states.
"""

from __future__ import annotations

import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from skilltransfer import task_table
from skilltransfer.commands import tasks as tasks_command
from skilltransfer.envs import make_env
from skilltransfer.errors import UserError
from skilltransfer.tasks import quadruped

SPEEDS = (0.5, 3.0, 7.5, 12.0)


def _reward(env) -> float:
    return float(env.task.get_reward(env.physics))


def _set_planar_velocity(env, joint: str, speed: float, rootz: float = 0.0) -> None:
    """Rest pose shifted up by `rootz` (m), the whole body translating along `joint`."""
    with env.physics.reset_context():
        env.physics.named.data.qvel[joint] = speed
        env.physics.named.data.qpos["rootz"] = rootz


def _yaw_quaternion(yaw: float) -> list[float]:
    return [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]


def _set_quadruped(env, xy=(0.0, 0.0), yaw=0.0, velocity=(0.0, 0.0), upside_down=False) -> None:
    """Quadruped in its rest pose at `xy`, heading `yaw`, torso moving at world `velocity`."""
    physics = env.physics
    with physics.reset_context():
        quaternion = _yaw_quaternion(yaw)
        if upside_down:  # the yaw, then half a turn about the torso's x axis
            quaternion = [0.0, np.cos(yaw / 2), np.sin(yaw / 2), 0.0]
        physics.named.data.qpos["root"][:3] = [xy[0], xy[1], 0.57]
        physics.named.data.qpos["root"][3:] = quaternion
        physics.named.data.qvel["root"][:2] = velocity  # world frame for a free joint


# Cheetah and walker ---------------------------------------------------------------------------


@pytest.mark.parametrize("task, run_speed", [("cheetah", 10.0), ("walker", 8.0)])
def test_run_any_pays_forward_and_backward_alike(task, run_speed):
    env = make_env(f"{task}_run_any")
    for speed in SPEEDS:
        _set_planar_velocity(env, "rootx", speed)
        forward = _reward(env)
        _set_planar_velocity(env, "rootx", -speed)
        backward = _reward(env)
        assert forward == pytest.approx(backward, abs=1e-9)
        if task == "cheetah":
            assert forward == pytest.approx(min(speed / run_speed, 1.0), abs=1e-6)
    _set_planar_velocity(env, "rootx", 0.0)
    floor = 1 / 6 if task == "walker" else 0.0  # the walker's standing floor (rest pose: 1)
    assert _reward(env) == pytest.approx(floor, abs=1e-6)


@pytest.mark.parametrize("task", ["cheetah", "walker"])
def test_run_backward_pays_nothing_for_forward_motion(task):
    env = make_env(f"{task}_run_backward")
    any_env = make_env(f"{task}_run_any")
    _set_planar_velocity(env, "rootx", 0.0)
    still = _reward(env)  # 0, or the walker's standing floor
    for speed in SPEEDS:
        _set_planar_velocity(env, "rootx", speed)
        assert _reward(env) == pytest.approx(still, abs=1e-9)
        _set_planar_velocity(env, "rootx", -speed)
        _set_planar_velocity(any_env, "rootx", -speed)
        # Backward, it pays exactly what the broad task pays.
        assert _reward(env) == pytest.approx(_reward(any_env), abs=1e-9)
        assert _reward(env) > still


@pytest.mark.parametrize(
    "task, sign, band, margin",
    [
        ("cheetah_slow_backward", -1, (1.0, 1.5), 1.0),
        ("cheetah_slow_forward", 1, (1.0, 1.5), 1.0),
        ("walker_slow_backward", -1, (0.4, 0.6), 0.4),
    ],
)
def test_slow_targets_pay_a_band_of_speeds_in_one_direction_only(task, sign, band, margin):
    env = make_env(task)
    floor = 1 / 6 if task.startswith("walker") else 0.0  # the walker's standing floor

    def paid(speed: float) -> float:
        """The band's own value (0 to 1) at `speed` m/s along the target's direction."""
        _set_planar_velocity(env, "rootx", sign * speed)
        return (_reward(env) - floor) / (1 - floor)

    for inside in np.linspace(*band, 5):
        assert paid(inside) == pytest.approx(1.0, abs=1e-6)
    assert paid(0.0) == pytest.approx(0.0, abs=1e-6)
    assert paid(band[1] + margin) == pytest.approx(0.0, abs=1e-6)  # running earns nothing
    assert paid(8.0) == pytest.approx(0.0, abs=1e-6)
    assert paid(band[1] + margin / 2) == pytest.approx(0.5, abs=1e-6)  # linear in between
    assert paid(band[0] / 2) == pytest.approx(0.5, abs=1e-6)
    for other_way in (0.5, 1.2, 4.0):
        assert paid(-other_way) == pytest.approx(0.0, abs=1e-6)


def test_walker_reward_is_the_standing_term_times_walker_runs_speed_shape():
    env = make_env("walker_run_any")
    _set_planar_velocity(env, "rootx", 4.0)  # rest pose: torso 1.3 m high, upright
    assert env.physics.torso_height() > 1.2
    assert _reward(env) == pytest.approx((1 + 5 * 0.5) / 6, abs=1e-6)  # stand 1, speed 4 / 8
    _set_planar_velocity(env, "rootx", 4.0, rootz=-0.9)  # torso dropped to ~0.4 m
    # stand falls to ~(3 * 0 + 1) / 4: only the upright quarter is left
    assert _reward(env) == pytest.approx(0.25 * (1 + 5 * 0.5) / 6, rel=0.1)


# Quadruped ------------------------------------------------------------------------------------


def test_quadruped_run_any_is_direction_invariant():
    env = make_env("quadruped_run_any")
    speed = 3.0
    rewards = []
    for yaw in np.linspace(0, 2 * np.pi, 5, endpoint=False):
        for direction in np.linspace(0, 2 * np.pi, 7, endpoint=False):
            velocity = speed * np.array([np.cos(direction), np.sin(direction)])
            _set_quadruped(env, yaw=yaw, velocity=velocity)
            np.testing.assert_allclose(env.physics.world_velocity()[:2], velocity, atol=1e-9)
            rewards.append(_reward(env))
    # Upright (upright term 1), so the reward is the suite's run shape: (1 + 3 / 5) / 2.
    np.testing.assert_allclose(rewards, (1 + speed / 5.0) / 2, atol=1e-6)
    _set_quadruped(env, velocity=(0.0, 0.0))
    assert _reward(env) == pytest.approx(0.5, abs=1e-6)  # the floor for standing upright


def test_quadruped_walk_away_pays_the_speed_away_from_the_start():
    env = make_env("quadruped_walk_away")
    for angle in np.linspace(0, 2 * np.pi, 5, endpoint=False):
        out = np.array([np.cos(angle), np.sin(angle)])
        side = np.array([-out[1], out[0]])
        # At 3 m from the start in direction `out`, heading anywhere.
        cases = [
            (0.2 * out, 0.7),  # away at 0.2 m/s: (1 + 0.2 / 0.5) / 2
            (-0.2 * out, 0.3),  # back toward the start
            (0.3 * side, 0.5),  # across: no distance gained, the standing reward
            (0.3 * side + 0.1 * out, 0.6),
            (2.0 * out, 1.0),  # saturated beyond 0.5 m/s
            (-2.0 * out, 0.0),
        ]
        for velocity, expected in cases:
            _set_quadruped(env, xy=3 * out, yaw=angle + 1.0, velocity=velocity)
            assert _reward(env) == pytest.approx(expected, abs=1e-6), (angle, velocity)
    # At the start itself any direction is away.
    _set_quadruped(env, velocity=(0.0, -0.25))
    assert _reward(env) == pytest.approx(0.75, abs=1e-6)
    _set_quadruped(env, velocity=(0.0, 0.0))
    assert _reward(env) == pytest.approx(0.5, abs=1e-6)


def test_quadruped_trot_away_pays_walk_aways_slope_on_up_to_1_m_s():
    """(1 + clip(v_away / 0.5, -1, 2)) / 3: 2/3 of walk_away's reward below 0.5 m/s."""
    trot, walk = make_env("quadruped_trot_away"), make_env("quadruped_walk_away")
    out = np.array([0.6, 0.8])
    for speed, expected in [
        (-1.0, 0.0),
        (-0.25, 0.5 / 3),
        (0.0, 1 / 3),
        (0.25, 0.5),
        (0.5, 2 / 3),
        (0.75, 5 / 6),
        (1.0, 1.0),
        (3.0, 1.0),
    ]:
        for env in (trot, walk):
            _set_quadruped(env, xy=2 * out, yaw=0.3, velocity=speed * out)
        assert _reward(trot) == pytest.approx(expected, abs=1e-6), speed
        if speed <= 0.5:
            assert _reward(trot) == pytest.approx(2 / 3 * _reward(walk), abs=1e-6), speed


def test_quadruped_walk_along_pays_world_axes_and_their_mean():
    """walk_x / walk_y pay (1 + clip(v_axis / 0.5, -1, 1)) / 2 whatever the heading; walk_xy
    the mean of the two, so a diagonal walk earns sqrt(2) times an axis walk's gain."""
    x, y, xy = (make_env(f"quadruped_walk_{axes}") for axes in ("x", "y", "xy"))
    cases = [  # world velocity -> (walk_x, walk_y)
        ((0.0, 0.0), (0.5, 0.5)),
        ((0.2, 0.0), (0.7, 0.5)),
        ((-0.2, 0.0), (0.3, 0.5)),
        ((0.0, 0.3), (0.5, 0.8)),
        ((2.0, -2.0), (1.0, 0.0)),
        ((0.2 / np.sqrt(2), 0.2 / np.sqrt(2)), (0.5 + 0.1 * np.sqrt(2), 0.5 + 0.1 * np.sqrt(2))),
    ]
    for yaw in (0.0, 2.0, -2.5):
        for velocity, (rx, ry) in cases:
            for env in (x, y, xy):
                _set_quadruped(env, xy=(1.0, -2.0), yaw=yaw, velocity=velocity)
            assert _reward(x) == pytest.approx(rx, abs=1e-6), (yaw, velocity)
            assert _reward(y) == pytest.approx(ry, abs=1e-6), (yaw, velocity)
            assert _reward(xy) == pytest.approx((rx + ry) / 2, abs=1e-6), (yaw, velocity)
    _set_quadruped(xy, velocity=(0.2, 0.0))
    along_x = _reward(xy) - 0.5
    _set_quadruped(xy, velocity=(0.2 / np.sqrt(2), 0.2 / np.sqrt(2)))
    assert _reward(xy) - 0.5 == pytest.approx(np.sqrt(2) * along_x, abs=1e-6)
    _set_quadruped(x, velocity=(0.5, 0.0), upside_down=True)
    assert _reward(x) == pytest.approx(0.0, abs=1e-9)


def test_quadruped_upright_term_scales_the_reward():
    env = make_env("quadruped_run_any")
    _set_quadruped(env, velocity=(5.0, 0.0))
    assert _reward(env) == pytest.approx(1.0, abs=1e-6)
    _set_quadruped(env, velocity=(5.0, 0.0), upside_down=True)
    assert env.physics.torso_upright() == pytest.approx(-1.0, abs=1e-9)
    assert _reward(env) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    "task", ["quadruped_run_any", "quadruped_walk_away", "quadruped_goal_wall"]
)
def test_quadruped_starts_upright_at_a_random_heading(task):
    env = make_env(task, seed=3)
    headings = []
    for _ in range(6):
        obs = env.reset().observation
        assert obs["torso_upright"] > 0.999  # the suite's start would be tilted or upside down
        assert np.allclose(obs["position"], 0.0, atol=1e-6)
        assert env.physics.data.ncon == 0  # dropped from just above the floor
        headings.append(np.arctan2(obs["heading"][1], obs["heading"][0]))
    assert np.ptp(headings) > 1.0  # the heading varies from episode to episode


def test_quadruped_observes_world_position_and_heading():
    env = make_env("quadruped_goal_wall")
    _set_quadruped(env, xy=(1.5, -2.0), yaw=np.pi / 3)
    observation = env.task.get_observation(env.physics)
    np.testing.assert_allclose(observation["position"], [1.5, -2.0], atol=1e-9)
    np.testing.assert_allclose(
        observation["heading"], [np.cos(np.pi / 3), np.sin(np.pi / 3)], atol=1e-9
    )


@pytest.mark.parametrize("layout", list(quadruped.LAYOUTS))
def test_goal_reward_grows_along_the_way_around(layout):
    env = make_env(f"quadruped_goal_{layout}")
    spec = quadruped.LAYOUTS[layout]
    path = spec.free_path()
    _set_quadruped(env, xy=spec.goal)
    assert _reward(env) == pytest.approx(1.0, abs=1e-6)
    _set_quadruped(env)  # upright at the start: the floor, 1/2
    assert _reward(env) == pytest.approx(0.5, abs=1e-6)
    # Walk the shortest path, start -> its bends -> goal: the reward rises at every step.
    bends = path.route((0.0, 0.0))
    assert len(bends) >= 3  # the straight path is blocked: it bends at least once
    values = []
    for a, b in zip(bends, bends[1:]):
        for t in np.linspace(0, 1, 6)[1:]:
            _set_quadruped(env, xy=a + t * (b - a))
            values.append(_reward(env))
    assert np.all(np.diff(values) > 0)
    assert values[-1] == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize(
    "layout, against_wall, way_around",
    [
        ("wall", (3.5, 0.0), (4.0, 3.6)),  # pressing on the wall / just past its end
        ("umaze", (1.0, 0.0), (-0.9, 1.9)),  # on the U's bottom / just out past its arm
        ("hallway", (1.0, 1.5), (0.5, 4.8)),  # on the right wall / at the corridor's end
    ],
)
def test_going_around_pays_more_than_pressing_against_the_wall(layout, against_wall, way_around):
    """The goal is nearer in a straight line from the wall, but the reward follows the free path:
    no trap for a policy that is greedy on it (the Gaussian of the straight-line distance had
    one)."""
    env = make_env(f"quadruped_goal_{layout}")
    goal = np.asarray(quadruped.LAYOUTS[layout].goal)
    assert np.linalg.norm(goal - against_wall) < np.linalg.norm(goal - way_around)
    _set_quadruped(env, xy=against_wall)
    at_wall = _reward(env)
    _set_quadruped(env, xy=way_around)
    assert _reward(env) > at_wall + 0.05


def _wall_geoms(physics) -> set[int]:
    """Ids of the maze's wall geoms; none in a task without walls."""
    ids = (
        mujoco.mj_name2id(physics.model.ptr, mujoco.mjtObj.mjOBJ_GEOM, f"maze_wall_{i}")
        for i in range(physics.model.ngeom)
    )
    return {i for i in ids if i >= 0}


def _straight_path_hit(env, goal) -> float:
    """Distance along the straight start-goal line, at torso height, to the first wall."""
    physics = env.physics
    _set_quadruped(env, xy=(-50.0, -50.0))  # out of the ray's way
    direction = np.append(goal / np.linalg.norm(goal), 0.0)
    geom = np.array([-1], dtype=np.int32)
    distance = mujoco.mj_ray(
        physics.model.ptr,
        physics.data.ptr,
        np.array([0.0, 0.0, 0.5]),
        direction,
        None,
        1,
        -1,
        geom,
    )
    assert geom[0] in _wall_geoms(physics), "the straight path must hit a maze wall"
    assert 0.0 < distance < np.linalg.norm(goal)
    return float(distance)


def _launch(env, start, direction, speed=6.0, seconds=1.5) -> tuple[float, bool]:
    """Throw the quadruped along `direction`; the farthest progress and whether it hit a wall."""
    physics = env.physics
    yaw = float(np.arctan2(direction[1], direction[0]))
    _set_quadruped(env, xy=start, yaw=yaw, velocity=speed * direction)
    walls = _wall_geoms(physics)
    farthest, touched = -np.inf, False
    for _ in range(int(seconds / physics.timestep())):
        physics.step()
        farthest = max(farthest, float((physics.torso_xy() - start) @ direction))
        contacts = physics.data.contact[: physics.data.ncon]
        touched |= any(c.geom1 in walls or c.geom2 in walls for c in contacts)
    return farthest, touched


@pytest.mark.parametrize("layout", list(quadruped.LAYOUTS))
def test_walls_block_the_straight_path(layout):
    env = make_env(f"quadruped_goal_{layout}")
    goal = np.asarray(quadruped.LAYOUTS[layout].goal)
    direction = goal / np.linalg.norm(goal)
    hit = _straight_path_hit(env, goal)
    start = direction * (hit - 1.5)
    farthest, touched = _launch(env, start, direction)
    assert touched
    assert farthest < 1.5  # the torso never reaches the wall's face
    # The same throw on the open floor of quadruped_run_any carries well past that point.
    farthest_open, touched_open = _launch(make_env("quadruped_run_any"), start, direction)
    assert not touched_open
    assert farthest_open > 2.5


@pytest.mark.parametrize("layout", list(quadruped.LAYOUTS))
def test_the_start_is_clear_of_walls(layout):
    env = make_env(f"quadruped_goal_{layout}", seed=1)
    walls = _wall_geoms(env.physics)
    for _ in range(5):
        env.reset()
        contacts = env.physics.data.contact[: env.physics.data.ncon]
        assert not any(c.geom1 in walls or c.geom2 in walls for c in contacts)


# Swimmer --------------------------------------------------------------------------------------


def test_swimmer_pays_speed_in_any_direction():
    env = make_env("swimmer_swim_any")
    for speed in (0.05, 0.1, 0.3):
        rewards = []
        for angle in np.linspace(0, 2 * np.pi, 6, endpoint=False):
            with env.physics.reset_context():
                env.physics.named.data.qvel["rootx"] = speed * np.cos(angle)
                env.physics.named.data.qvel["rooty"] = speed * np.sin(angle)
            np.testing.assert_allclose(np.linalg.norm(env.physics.com_velocity()), speed, rtol=1e-9)
            rewards.append(_reward(env))
        np.testing.assert_allclose(rewards, min(speed / 0.2, 1.0), atol=1e-9)


def test_swimmer_at_rest_earns_nothing_whatever_the_target():
    env = make_env("swimmer_swim_any")
    with env.physics.reset_context():
        pass  # the rest pose, at zero velocity
    # The nose on the target: what the suite's swimmer6 pays most for.
    env.physics.named.model.geom_pos["target", :2] = env.physics.named.data.geom_xpos["nose", :2]
    env.physics.forward()
    assert env.physics.nose_to_target_dist() == pytest.approx(0.0, abs=1e-9)
    assert _reward(env) == pytest.approx(0.0, abs=1e-12)


# The listing ----------------------------------------------------------------------------------


def test_listing_json_has_the_documented_fields(capsys):
    assert tasks_command.main(["--json", "multigoal", "quadruped_goal_umaze", "lqr_lqr_2_1"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [row["name"] for row in rows] == ["multigoal", "quadruped_goal_umaze", "lqr_lqr_2_1"]
    description = rows[0].pop("description")
    assert isinstance(description, str) and "goal" in description.lower()
    assert rows[0] == {
        "name": "multigoal",
        "family": "multigoal",
        "observation_dim": 2,
        "action_dim": 2,
        "episode_steps": 30,
    }
    assert rows[1]["family"] == "quadruped"
    assert (rows[1]["observation_dim"], rows[1]["action_dim"]) == (82, 12)
    assert rows[1]["episode_steps"] == 1000
    assert rows[2]["episode_steps"] is None  # lqr has no time limit


def test_listing_table_and_family_filter(capsys):
    assert tasks_command.main(["--family", "cheetah"]) == 0
    table, note = capsys.readouterr().out.split("\n\n")
    assert note.startswith("family: ")
    lines = table.splitlines()
    assert lines[0].split()[:5] == ["name", "family", "obs", "act", "steps"]
    names = [line.split()[0] for line in lines[1:]]
    assert names == [
        "cheetah_run",
        "cheetah_run_any",
        "cheetah_run_backward",
        "cheetah_slow_backward",
        "cheetah_slow_forward",
    ]
    assert all(line.split()[1:5] == ["cheetah", "17", "6", "1000"] for line in lines[1:])


def test_listing_table_is_the_live_catalog():
    """The recorded rows are what building every task gives now (else `make tasks-table`)."""
    table = json.loads(task_table.TABLE.read_text())
    assert table["built_from"] == task_table.built_from(), "run `make tasks-table`"
    assert table["rows"] == task_table.live_rows(), "run `make tasks-table`"


def test_listing_is_fast_and_explains_families():
    """No environment is built and dm_control is never imported for the listing."""
    script = (
        "import sys; from skilltransfer.cli import main; code = main(['tasks']); "
        "assert code == 0 and 'dm_control' not in sys.modules and 'torch' not in sys.modules"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "family: tasks with identical observation and action specs" in done.stdout
    assert "quadruped_walk is in quadruped_move" in done.stdout


def test_listing_unknown_names_suggest_close_ones():
    with pytest.raises(UserError, match="did you mean .*quadruped_goal_umaze"):
        tasks_command.main(["quadruped_goal_umaz"])
    with pytest.raises(UserError, match="unknown family 'cheeta'; did you mean cheetah"):
        tasks_command.main(["--family", "cheeta"])

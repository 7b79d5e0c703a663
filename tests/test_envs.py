"""The catalog and `make_env`: names, families, specs, seeding, the agent's view of a task."""

from __future__ import annotations

import dm_env
import numpy as np
import pytest

from skilltransfer.envs import (
    ObservationFlattener,
    catalog,
    episode_steps,
    make_env,
    task_info,
)
from skilltransfer.errors import UserError

CUSTOM = {
    "cheetah": [
        "cheetah_run_any",
        "cheetah_run_backward",
        "cheetah_slow_backward",
        "cheetah_slow_forward",
    ],
    "walker": ["walker_run_any", "walker_run_backward", "walker_slow_backward"],
    "quadruped": [
        "quadruped_run_any",
        "quadruped_walk_away",
        "quadruped_trot_away",
        "quadruped_walk_x",
        "quadruped_walk_y",
        "quadruped_walk_xy",
        "quadruped_goal_wall",
        "quadruped_goal_hallway",
        "quadruped_goal_umaze",
    ],
    "swimmer": ["swimmer_swim_any"],
}
CUSTOM_TASKS = [name for names in CUSTOM.values() for name in names]
# the paper's pair, then the composition pairs of docs/compose.md
MULTIGOAL_TASKS = ["multigoal", "multigoal_single", "multigoal_up", "multigoal_right_up"]
MULTIGOAL_TASKS += ["multigoal_x5", "multigoal_y5", "multigoal_corner"]


def _signature(env: dm_env.Environment) -> tuple:
    """What a checkpoint depends on: observation names, shapes, dtypes and the action shape."""
    observations = tuple(
        (name, tuple(spec.shape), np.dtype(spec.dtype).str)
        for name, spec in env.observation_spec().items()
    )
    return observations, tuple(env.action_spec().shape)


def test_catalog_names_every_suite_task_multigoal_and_the_custom_tasks():
    # Imported here, after skilltransfer has chosen a headless GL backend for dm_control.
    from dm_control import suite

    names = set(catalog())
    assert {f"{domain}_{task}" for domain, task in suite.ALL_TASKS} <= names
    assert {"cheetah_run", "point_mass_easy", "ball_in_cup_catch"} <= names
    assert set(MULTIGOAL_TASKS) <= names
    assert set(CUSTOM_TASKS) <= names
    assert len(names) == len(suite.ALL_TASKS) + len(MULTIGOAL_TASKS) + len(CUSTOM_TASKS)


def test_custom_families_hold_their_broad_task_and_targets():
    families = {}
    for info in catalog().values():
        families.setdefault(info.family, []).append(info.name)
    for family, names in CUSTOM.items():
        assert set(names) <= set(families[family])
    # Suite members where the specs agree; none of the suite's quadrupeds (other specs).
    assert "cheetah_run" in families["cheetah"]
    assert {"walker_stand", "walker_walk", "walker_run"} <= set(families["walker"])
    assert "swimmer_swimmer6" in families["swimmer"]
    assert "swimmer_swimmer15" not in families["swimmer"]
    assert sorted(families["quadruped"]) == sorted(CUSTOM["quadruped"])
    assert task_info("quadruped_run").family == "quadruped_move"


def test_every_family_shares_observation_and_action_specs():
    """The rule that lets a checkpoint move between tasks, over the whole catalog."""
    signatures: dict[str, dict[tuple, list[str]]] = {}
    for name, info in catalog().items():
        signature = _signature(make_env(name))
        signatures.setdefault(info.family, {}).setdefault(signature, []).append(name)
    mixed = {
        family: list(groups.values()) for family, groups in signatures.items() if len(groups) > 1
    }
    assert not mixed, f"families whose members' specs differ: {mixed}"


def test_unknown_task_suggests_close_names():
    with pytest.raises(
        UserError, match=r"unknown task 'cheetah_runany'; did you mean .*cheetah_run_any"
    ):
        make_env("cheetah_runany")
    with pytest.raises(UserError, match="unknown task"):
        task_info("no_such_thing_at_all")


@pytest.mark.parametrize("name", ["cheetah_run", *CUSTOM_TASKS])
def test_mujoco_tasks_step_like_control_environments(name):
    """Observations match the spec, rewards lie in [0, 1], and the time limit truncates
    (discount 1, so the agent bootstraps) exactly at `episode_steps`."""
    env = make_env(name, seed=0)
    spec = env.action_spec()
    assert (spec.minimum == -1.0).all() and (spec.maximum == 1.0).all()
    timestep = env.reset()
    for key, obs_spec in env.observation_spec().items():
        assert np.shape(timestep.observation[key]) == obs_spec.shape, key
    rng = np.random.default_rng(0)
    steps = 0
    while not timestep.last():
        timestep = env.step(rng.uniform(-1, 1, spec.shape))
        steps += 1
        assert 0.0 <= timestep.reward <= 1.0
    if steps == episode_steps(env):  # no early termination: a truncation
        assert timestep.discount == 1.0
    else:
        assert steps < episode_steps(env) and timestep.discount == 0.0


def test_actions_map_from_the_unit_box_to_the_task_bounds():
    env = make_env("quadruped_goal_umaze")  # mixed bounds: [-1, 1], [-1, 1.1], [-0.8, 0.8]
    raw = env.unwrapped.action_spec()
    np.testing.assert_allclose(env.to_task_action(-np.ones(12)), raw.minimum)
    np.testing.assert_allclose(env.to_task_action(np.ones(12)), raw.maximum)
    np.testing.assert_allclose(env.to_task_action(np.zeros(12)), (raw.minimum + raw.maximum) / 2)
    np.testing.assert_allclose(env.to_task_action(5 * np.ones(12)), raw.maximum)  # clipped
    env.reset()
    env.step(np.ones(12))
    np.testing.assert_allclose(env.physics.data.ctrl, raw.maximum)


def test_observations_flatten_in_the_recorded_spec_order():
    env = make_env("quadruped_goal_wall")
    flatten = ObservationFlattener(env.observation_spec())
    assert flatten.keys == [
        "egocentric_state",
        "torso_velocity",
        "torso_upright",
        "imu",
        "force_torque",
        "position",
        "heading",
    ]
    assert flatten.dim == 44 + 3 + 1 + 6 + 24 + 2 + 2
    observation = env.reset().observation
    flat = flatten(observation)
    assert flat.shape == (flatten.dim,) and flat.dtype == np.float32
    np.testing.assert_allclose(flat[-4:-2], observation["position"], rtol=1e-6)
    np.testing.assert_allclose(flat[-2:], observation["heading"], rtol=1e-6)
    assert flatten.describe()[-1] == {"name": "heading", "shape": [2]}


@pytest.mark.parametrize("name", CUSTOM_TASKS)
def test_seeded_resets_repeat_and_seeds_differ(name):
    first = ObservationFlattener(make_env(name).observation_spec())
    a, b, c = (make_env(name, seed=seed) for seed in (3, 3, 4))
    for _ in range(2):  # the second reset too: the seed fixes the whole sequence
        obs_a, obs_b, obs_c = (first(env.reset().observation) for env in (a, b, c))
        np.testing.assert_array_equal(obs_a, obs_b)
        assert not np.array_equal(obs_a, obs_c)


@pytest.mark.parametrize("name", CUSTOM_TASKS)
def test_random_action_rollouts_stay_finite(name):
    env = make_env(name, seed=0)
    flatten = ObservationFlattener(env.observation_spec())
    rng = np.random.default_rng(0)
    env.reset()
    for _ in range(100):
        step = env.step(rng.uniform(-1, 1, env.action_spec().shape))
        assert np.isfinite(flatten(step.observation)).all()
        assert 0.0 <= step.reward <= 1.0


@pytest.mark.parametrize(
    "custom, suite_task, same_start",
    [
        ("cheetah_run_any", "cheetah_run", True),
        ("walker_run_backward", "walker_run", True),
        ("swimmer_swim_any", "swimmer_swimmer6", True),
        ("quadruped_run_any", "quadruped_run", False),  # ours starts upright (tasks/quadruped.py)
    ],
)
def test_custom_tasks_step_their_suite_domain_unchanged(custom, suite_task, same_start):
    """Same seed (or start state), same actions: the suite task's observations (shared part)."""
    mine, theirs = make_env(custom, seed=5), make_env(suite_task, seed=5)
    rng = np.random.default_rng(1)
    first = (mine.reset(), theirs.reset())
    if not same_start:  # put the suite's quadruped where ours starts; compare from a step on
        with theirs.physics.reset_context():
            theirs.physics.set_state(mine.physics.get_state())
        zero = np.zeros(mine.action_spec().shape)
        first = (mine.step(zero), theirs.step(zero))
    steps = [first]
    for _ in range(50):
        action = rng.uniform(-1, 1, mine.action_spec().shape)
        steps.append((mine.step(action), theirs.step(action)))
    for ours, suites in steps:
        for key, value in suites.observation.items():
            np.testing.assert_array_equal(ours.observation[key], value)


def test_episode_steps():
    assert episode_steps(make_env("multigoal")) == 30
    assert episode_steps(make_env("lqr_lqr_2_1")) is None
    for name in CUSTOM_TASKS:
        assert episode_steps(make_env(name)) == 1000


def test_an_episode_lasts_its_episode_steps():
    env = make_env("cheetah_run_backward")
    env.reset()
    steps = 1
    while not env.step(np.zeros(6)).last():
        steps += 1
    assert steps == episode_steps(env) == 1000

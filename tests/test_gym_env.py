"""make_gym_env: Gymnasium's env checker on every family, time limits, seeding, rendering."""

import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import skilltransfer  # noqa: E402
from skilltransfer.envs import ObservationFlattener, catalog  # noqa: E402
from skilltransfer.episodes import run_episode  # noqa: E402
from skilltransfer.errors import UserError  # noqa: E402


def one_task_per_family() -> list[str]:
    first: dict[str, str] = {}
    for name, info in catalog().items():
        first.setdefault(info.family, name)
    return sorted(first.values())


def checked(task: str) -> None:
    """Gymnasium's checker passes; its only complaint may be the unbounded observations."""
    env = skilltransfer.make_gym_env(task, seed=1)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    others = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert not others, others
    assert env.observation_space.dtype == np.float32
    assert env.action_space.dtype == np.float32 and env.action_space.high.max() == 1.0
    env.close()


@pytest.mark.parametrize("task", ["multigoal", "cheetah_run_any", "quadruped_goal_wall"])
def test_env_checker_passes(task):
    checked(task)


@pytest.mark.slow
@pytest.mark.parametrize("task", one_task_per_family())
def test_env_checker_passes_on_every_family(task):
    checked(task)


def test_time_limit_truncates_and_goals_terminate():
    env = skilltransfer.make_gym_env("multigoal", seed=0)
    env.reset()
    for step in range(1, 31):
        _, _, terminated, truncated, _ = env.step(np.zeros(2, np.float32))
        assert not terminated and truncated == (step == 30)
    env.reset()
    for _ in range(10):  # straight at the (5, 0) goal
        _, _, terminated, truncated, _ = env.step(np.array([1, 0], np.float32))
        if terminated:
            break
    assert terminated and not truncated
    assert skilltransfer.make_gym_env("cheetah_run", seed=0).max_episode_steps == 1000


def test_seeds_match_make_env():
    env = skilltransfer.make_gym_env("cheetah_run_any", seed=5)
    reference = skilltransfer.make_env("cheetah_run_any", seed=5)
    flatten = ObservationFlattener(reference.observation_spec())
    first, _ = env.reset()
    np.testing.assert_array_equal(first, flatten(reference.reset().observation))
    again, _ = env.reset(seed=5)
    np.testing.assert_array_equal(first, again)
    other, _ = env.reset(seed=6)
    assert not np.array_equal(first, other)


def test_policy_acts_in_a_gym_loop(pretrained):
    policy = skilltransfer.load_policy("base", seed=2)
    env = skilltransfer.make_gym_env(policy.task, seed=2)
    gym_returns = []
    for _ in range(2):
        observation, _ = env.reset()
        total, done = 0.0, False
        while not done:
            observation, reward, terminated, truncated, _ = env.step(policy.act(observation))
            total, done = total + reward, terminated or truncated
        gym_returns.append(total)
    # the same episodes as the dm_env loop that evaluate runs
    policy = skilltransfer.load_policy("base", seed=2)
    dm = skilltransfer.make_env(policy.task, seed=2)
    flatten = ObservationFlattener(dm.observation_spec())
    dm_returns = [run_episode(dm, flatten, policy.act).return_ for _ in range(2)]
    np.testing.assert_allclose(gym_returns, dm_returns, rtol=1e-12)


def test_render_rgb_array_multigoal():
    env = skilltransfer.make_gym_env("multigoal", seed=0, render_mode="rgb_array")
    env.reset()
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
    assert (frame == (200, 30, 30)).all(axis=-1).any()  # the point is drawn


def test_render_rgb_array_mujoco():
    env = skilltransfer.make_gym_env("cheetah_run", seed=0, render_mode="rgb_array")
    env.reset()
    try:
        frame = env.render()
    except Exception as error:  # no EGL/OSMesa here: nothing to check
        pytest.skip(f"no offscreen OpenGL: {type(error).__name__}: {error}")
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8 and frame.std() > 0


def test_user_errors():
    with pytest.raises(UserError, match="did you mean cheetah_run"):
        skilltransfer.make_gym_env("cheetah_rn")
    with pytest.raises(UserError, match="render_mode 'human'"):
        skilltransfer.make_gym_env("multigoal", render_mode="human")


@pytest.mark.slow
def test_sb3_sac_trains_on_a_catalog_task():
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = skilltransfer.make_gym_env("cheetah_run_any", seed=0)
    sb3_check_env(env)
    model = sb3.SAC("MlpPolicy", env, learning_starts=100, batch_size=64, seed=0, device="cpu")
    model.learn(total_timesteps=300)
    assert model.num_timesteps == 300 and model.logger.name_to_value  # updates ran
    action, _ = model.predict(env.reset()[0], deterministic=True)
    assert env.action_space.contains(action)


def test_gymnasium_make_round_trip_matches_make_gym_env():
    import skilltransfer.gym_env  # noqa: F401  (the import registers the catalog)

    made = gymnasium.make("skilltransfer/cheetah_run")
    direct = skilltransfer.make_gym_env("cheetah_run", seed=3)
    assert made.observation_space == direct.observation_space
    assert made.action_space == direct.action_space
    obs, info = made.reset(seed=3)
    assert obs.shape == direct.reset(seed=3)[0].shape == (17,) and info == {}
    np.testing.assert_array_equal(obs, direct.reset(seed=3)[0])  # same task, same seed
    step = made.step(made.action_space.sample())
    assert step[0].shape == (17,) and isinstance(step[1], float)
    assert step[2:4] == (False, False)
    made.close()
    direct.close()
    assert "skilltransfer/walker_walk" in gymnasium.registry  # every task, not only one


def test_gymnasium_make_imports_the_module_itself_and_refuses_unknown_tasks():
    env = gymnasium.make("skilltransfer.gym_env:skilltransfer/multigoal")
    assert env.reset(seed=0)[0].shape == (2,)
    env.close()
    with pytest.raises(gymnasium.error.NameNotFound):
        gymnasium.make("skilltransfer/walker_wlak")


def test_vector_env_steps_a_batch():
    envs = skilltransfer.make_vec_env("multigoal", 3, seed=5)
    obs, _ = envs.reset(seed=5)
    assert obs.shape == (3, 2) and envs.action_space.shape == (3, 2)
    obs, rewards, terminated, truncated, _ = envs.step(envs.action_space.sample())
    assert obs.shape == (3, 2) and rewards.shape == terminated.shape == truncated.shape == (3,)
    envs.close()
    with pytest.raises(UserError, match="n >= 1"):
        skilltransfer.make_vec_env("multigoal", 0)

"""train.augment_rotation: the rotation of sampled batches, the symmetry it relies on, and its
one-line refusal on tasks without that symmetry."""

import math

import mujoco
import numpy as np
import pytest
import torch

from skilltransfer.augment import PlanarRotation
from skilltransfer.cli import main
from skilltransfer.envs import ObservationFlattener, catalog, make_env


def _batch(n: int, dim: int, seed: int) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        "obs": torch.randn(n, dim, generator=g),
        "next_obs": torch.randn(n, dim, generator=g),
        "reward": torch.randn(n, generator=g),
    }


def test_rotation_turns_each_pair_of_a_transition_by_one_uniform_angle():
    batch = _batch(4096, 7, seed=0)
    before = {k: v.clone() for k, v in batch.items()}
    out = PlanarRotation([1, 4])(batch, torch.Generator().manual_seed(3))
    for key in batch:  # the sampled batch itself is not written
        assert torch.equal(batch[key], before[key])
    assert torch.equal(out["reward"], batch["reward"])
    for key in ("obs", "next_obs"):  # the other columns pass unchanged
        assert torch.equal(out[key][:, [0, 3, 6]], batch[key][:, [0, 3, 6]])

    def turn(key: str, x: int) -> torch.Tensor:
        b, o = batch[key][:, x : x + 2], out[key][:, x : x + 2]
        assert torch.allclose(o.norm(dim=1), b.norm(dim=1), atol=1e-5)
        delta = torch.atan2(o[:, 1], o[:, 0]) - torch.atan2(b[:, 1], b[:, 0])
        return torch.remainder(delta, 2 * math.pi)

    angle = turn("obs", 1)
    for key, x in (("obs", 4), ("next_obs", 1), ("next_obs", 4)):
        assert torch.allclose(torch.cos(turn(key, x) - angle), torch.ones(4096), atol=1e-4)
    # uniform on the circle: the mean of cos and sin near 0, every quarter about a quarter
    assert abs(float(torch.cos(angle).mean())) < 0.05
    assert abs(float(torch.sin(angle).mean())) < 0.05
    quarters = torch.bincount((angle / (math.pi / 2)).long().clamp(max=3), minlength=4)
    assert int(quarters.min()) > 4096 / 4 * 0.85
    again = PlanarRotation([1, 4])(batch, torch.Generator().manual_seed(3))
    assert torch.equal(again["obs"], out["obs"])  # the generator decides the angles


def _rotated_state(physics, theta: float) -> np.ndarray:
    """The physics state turned by theta about the vertical axis through the origin."""
    c, s = math.cos(theta), math.sin(theta)
    qpos, qvel = physics.data.qpos.copy(), physics.data.qvel.copy()
    qpos[:2] = [c * qpos[0] - s * qpos[1], s * qpos[0] + c * qpos[1]]
    turn = np.array([math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2)])  # about z
    w1, v1, w2, v2 = turn[0], turn[1:], qpos[3], qpos[4:7]
    qpos[3:7] = [w1 * w2 - v1 @ v2, *(w1 * v2 + w2 * v1 + np.cross(v1, v2))]
    # the free joint's linear velocity is in the world frame; its angular one in the body's
    qvel[:2] = [c * qvel[0] - s * qvel[1], s * qvel[0] + c * qvel[1]]
    return qpos, qvel


@pytest.mark.parametrize(
    "task", ["quadruped_walk_away", "quadruped_trot_away", "quadruped_run_any"]
)
def test_the_symmetric_tasks_reward_and_egocentric_fields_ignore_a_turn_about_the_start(task):
    """What augmentation assumes: turning the whole state about the start leaves the reward and
    every field but `xy_fields` as they were, and turns those."""
    fields = catalog()[task].xy_fields
    env, turned = make_env(task, seed=0), make_env(task, seed=1)
    env.reset(), turned.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):  # somewhere off the start, moving
        timestep = env.step(rng.uniform(-1, 1, env.action_spec().shape))
    physics, other = env.unwrapped.physics, turned.unwrapped.physics
    physics.data.qpos[:2] += [0.7, -0.4]  # so that "away" has a direction to turn
    for p in (physics, other):  # the contact solver from the same start in both, and with
        # round friction cones: the suite's pyramidal ones have edges along the world axes, so
        # under them a turned state's toe forces differ by up to ~15% (the symmetry is near)
        p.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_WARMSTART
        p.model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    physics.forward()
    theta = 2.1
    # set directly, not in reset_context, whose exit would recompute the actuators' states
    other.data.qpos[:], other.data.qvel[:] = _rotated_state(physics, theta)
    other.data.act[:], other.data.ctrl[:] = physics.data.act, physics.data.ctrl
    other.forward()
    task_a, task_b = env.unwrapped.task, turned.unwrapped.task
    assert task_b.get_reward(other) == pytest.approx(task_a.get_reward(physics), abs=1e-9)
    obs_a, obs_b = task_a.get_observation(physics), task_b.get_observation(other)
    c, s = math.cos(theta), math.sin(theta)
    for key in obs_a:
        expected = np.asarray(obs_a[key], dtype=float)
        if key in fields:
            expected = np.array(
                [c * expected[0] - s * expected[1], s * expected[0] + c * expected[1]]
            )
        assert np.allclose(obs_b[key], expected, rtol=1e-6, atol=1e-6), key
    assert timestep is not None


def test_flattener_columns_name_the_2_vector_fields():
    env = make_env("quadruped_walk_away", seed=0)
    flatten = ObservationFlattener(env.observation_spec())
    obs = flatten(env.reset().observation)
    columns = flatten.columns(("position", "heading"))
    heading = flatten.field(obs, "heading")
    assert np.array_equal(obs[columns[1] : columns[1] + 2], heading)
    with pytest.raises(ValueError, match="'imu' is not a 2-vector field"):
        flatten.columns(("imu",))


def test_augmentation_on_a_task_without_the_symmetry_is_refused_in_one_line(workdir, capsys):
    code = main(["pretrain", "task=quadruped_goal_wall", "train.augment_rotation=true"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1, err
    assert "quadruped_goal_wall is not one" in err[0]
    assert "quadruped_trot_away" in err[0] and "quadruped_walk_away" in err[0]
    assert not (workdir / "checkpoints").exists()


def test_compare_transfer_refuses_it_before_the_sweep(workdir, capsys):
    code = main(["compare-transfer", "task=quadruped_goal_umaze", "train.augment_rotation=true"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1 and "quadruped_goal_umaze is not one" in err[0], err


def test_a_short_augmented_run_trains_and_records_the_setting(workdir):
    args = [
        "pretrain",
        "task=quadruped_walk_away",
        "steps=120",
        "train.min_replay=60",
        "train.augment_rotation=true",
        "eval.interval=120",
        "eval.episodes=1",
        "agent.batch_size=16",
        "threads=1",
        "rollouts.eval=false",
        "name=aug",
    ]
    assert main(args) == 0
    from skilltransfer.registry import Registry

    meta = Registry("checkpoints").resolve("aug").metadata
    assert meta["config"]["train"]["augment_rotation"] is True
    assert meta["updates"] == 120 - 59

"""The Python API: load_policy reproduces evaluate, pretrain/finetune are the CLI's path."""

import json

import numpy as np
import pytest

import skilltransfer
from skilltransfer.cli import main
from skilltransfer.envs import ObservationFlattener
from skilltransfer.episodes import run_episode
from skilltransfer.errors import UserError


def test_load_policy_reproduces_evaluate(pretrained, capsys):
    argv = ["evaluate", "--from", "base", "episodes=3", "seed=4", "hydra.run.dir=ev", "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)  # --json: stdout is one JSON object
    assert summary["task"] == "multigoal"  # no task=: the checkpoint's own

    policy = skilltransfer.load_policy("base", seed=4)
    env = skilltransfer.make_env(policy.task, seed=4)
    flatten = ObservationFlattener(env.observation_spec())
    returns = [run_episode(env, flatten, policy.act).return_ for _ in range(3)]
    assert returns == summary["returns"]


def test_policy_takes_dict_or_flat_observations(pretrained):
    policy = skilltransfer.load_policy("base@v1", registry=pretrained / "checkpoints")
    assert policy.checkpoint.ref == "base@v1" and policy.task == "multigoal"
    assert list(policy.observation_spec) == ["position"] and policy.action_spec.shape == (2,)
    assert policy.metadata["env_steps"] == 100
    timestep = skilltransfer.make_env("multigoal", seed=0).reset()
    from_dict = policy.act(timestep.observation, deterministic=True)
    flat = timestep.observation["position"].astype(np.float32)
    np.testing.assert_array_equal(from_dict, policy.act(flat, deterministic=True))
    assert from_dict.shape == (2,) and np.all(np.abs(from_dict) <= 1)
    with pytest.raises(ValueError, match="reads 2"):
        policy.act(np.zeros(3))
    with pytest.raises(ValueError, match="lacks position"):
        policy.act({"velocity": np.zeros(2)})


def test_load_policy_unknown_reference_is_a_user_error(workdir):
    with pytest.raises(UserError, match="nothing"):
        skilltransfer.load_policy("nothing")


def test_pretrain_and_finetune_from_python(workdir):
    small = {"train.min_replay": 30, "eval.interval": 60, "eval.episodes": 1}
    base = skilltransfer.pretrain("multigoal", steps=60, name="py", run_dir="a", config=small)
    assert base.ref == "py@v1" and base.metadata["env_steps"] == 60
    assert json.loads((workdir / "a" / "run.json").read_text())["checkpoint"] == "py@v1"
    child = skilltransfer.finetune(
        "py", "multigoal_single", steps=60, seed=3, run_dir="b", config=small
    )
    assert child.ref == "multigoal_single@v1" and child.metadata["parent"] == "py@v1"
    assert child.metadata["seed"] == 3
    with pytest.raises(UserError, match="unknown config key 'eval.intervl'"):
        skilltransfer.pretrain("multigoal", config={"eval.intervl": 5})


def test_version_flag(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"skilltransfer {skilltransfer.__version__}"

"""The skills committed under checkpoints/: verified, indexable, and fine-tunable by path."""

import json
import shutil
from pathlib import Path

import pytest

from skilltransfer.cli import main
from skilltransfer.errors import UserError
from skilltransfer.registry import Registry
from skilltransfer.registry.folder import is_final
from skilltransfer.workflows.skill_agent import SKILL_KEYS

SHIPPED = Path(__file__).resolve().parent.parent / "checkpoints"
# skill folder -> (its version folder, the broad task it was trained on, a target of its family)
SKILLS = {
    "cheetah-run-any": ("v1", "cheetah_run_any", "cheetah_run_backward"),
    "walker-run-any": ("v1", "walker_run_any", "walker_run_backward"),
    "quadruped-run-any": ("v1", "quadruped_run_any", "quadruped_goal_wall"),
    # v2: 120k steps (v1, not shipped) continued to 240k with `pretrain resume=`
    "quadruped-walk-away": ("v2", "quadruped_walk_away", "quadruped_goal_wall"),
    # walk-away v2 fine-tuned 600k steps on trot_away (far, but toward few world directions)
    "quadruped-trot-away": ("v1", "quadruped_trot_away", "quadruped_goal_wall"),
    # trot-away v1 fine-tuned with train.augment_rotation: its +50k milestone (a kept save),
    # the travel criterion's skill (docs/results/quadruped_travel/)
    "quadruped-trot-any": ("v2", "quadruped_trot_away", "quadruped_goal_hallway"),
}


TINY = ["steps=40", "train.min_replay=20", "eval.interval=40", "eval.episodes=1"]


@pytest.mark.parametrize("name", sorted(SKILLS))
def test_a_shipped_skill_finetunes_by_path_with_its_own_agent(name, workdir, capsys):
    version, trained_on, target = SKILLS[name]
    folder = SHIPPED / name / version
    meta = json.loads((folder / "metadata.json").read_text())
    assert meta["task"] == trained_on and is_final(meta)
    argv = ["finetune", "--from", str(folder), f"task={target}", "hydra.run.dir=ft"]
    assert main([*argv, *TINY, "rollouts.eval=false"]) == 0
    child = Registry().resolve(target)  # the workdir's own registry: the shipped one untouched
    assert child.metadata["parent"] == str(folder)
    assert json.loads((workdir / "ft" / "run.json").read_text())["source"] == str(folder)
    # No agent overrides: the run trained with the skill's settings, and said so.
    theirs, ours = meta["config"]["agent"], child.metadata["config"]["agent"]
    assert {k: ours[k] for k in SKILL_KEYS if k in theirs} == {
        k: theirs[k] for k in SKILL_KEYS if k in theirs
    }
    err = capsys.readouterr().err
    assert f"agent settings from {name}@{version}:" in err
    assert f"starting from {name}@{version} ({folder}, weights sha256 " in err


def test_command_line_agent_keys_win_over_the_skill_and_warn(workdir, capsys):
    folder = SHIPPED / "cheetah-run-any" / "v1"  # trained with double Q, pre-tanh, tau 0.005
    argv = ["finetune", "--from", str(folder), "task=cheetah_run_backward", "hydra.run.dir=ft"]
    argv += ["agent.double_q=false", "agent.tau=0.01", "rollouts.eval=false", *TINY]
    assert main(argv) == 0
    agent = Registry().resolve("cheetah_run_backward").metadata["config"]["agent"]
    assert agent["double_q"] is False and agent["tau"] == 0.01
    assert agent["svgd_space"] == "pretanh"  # not given: the skill's
    err = capsys.readouterr().err
    # the skill's settings are the cheetah family's defaults (double Q, pre-tanh, Polyak)
    assert "agent settings from cheetah-run-any@v1: the same as the defaults here" in err
    assert (
        "warning: agent.double_q=false drops the second Q network cheetah-run-any@v1 was "
        "trained with" in err
    )
    assert (
        "warning: agent.tau=0.01 changes what cheetah-run-any@v1 was trained with (tau=0.005)"
        in err
    )


def test_other_hidden_sizes_are_refused_in_one_line(workdir, capsys):
    folder = SHIPPED / "cheetah-run-any" / "v1"
    argv = ["finetune", "--from", str(folder), "task=cheetah_run_backward", "hydra.run.dir=ft"]
    assert main([*argv, "agent.hidden=[64,64]", *TINY]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "agent.hidden=[64, 64] does not match cheetah-run-any@v1's" in err
    assert not (workdir / "ft").exists()


def test_evaluate_says_which_agent_settings_the_skill_has(workdir, capsys):
    folder = SHIPPED / "cheetah-run-any" / "v1"
    argv = ["evaluate", "--from", str(folder), "episodes=1", "hydra.run.dir=ev"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "agent settings from cheetah-run-any@v1: " in out and "double_q=true" in out


def test_shipped_skills_verify_and_appear_once_indexed(workdir, capsys):
    registry = workdir / "checkpoints"
    shutil.copytree(SHIPPED, registry, ignore=shutil.ignore_patterns("index*", ".gitkeep"))
    assert main(["checkpoints", "reindex"]) == 0
    assert main(["checkpoints", "verify"]) == 0
    capsys.readouterr()
    assert main(["checkpoints", "list", "--json"]) == 0
    listed = {entry["name"] for entry in json.loads(capsys.readouterr().out)}
    assert set(SKILLS) <= listed


def copy_shipped(registry: Path, *names: str) -> None:
    for name in names:
        shutil.copytree(SHIPPED / name, registry / name)


def test_shipped_folders_load_by_name_and_path_with_no_index(workdir):
    # A fresh clone: the folders are committed, .registry/ (the index) is not.
    copy_shipped(workdir / "checkpoints", *SKILLS)
    registry = Registry()
    assert registry.resolve("cheetah-run-any").ref == "cheetah-run-any@v1"
    assert {c.name for c in registry.list()} == set(SKILLS)
    by_path = registry.resolve("checkpoints/walker-run-any/v1")
    assert by_path.ref == "walker-run-any@v1" and registry.is_indexed(by_path)
    tensors, _ = registry.load("quadruped-walk-away@v2")  # verified like any indexed load
    assert tensors


def test_a_finished_folder_copied_beside_an_index_is_adopted(workdir):
    registry = Registry()
    copy_shipped(registry.root, "cheetah-run-any")
    registry.list()  # creates the index with the cheetah
    copy_shipped(registry.root, "walker-run-any")
    assert registry.unindexed() == []
    assert [c.ref for c in registry.list()] == ["cheetah-run-any@v1", "walker-run-any@v1"]


@pytest.mark.parametrize("damage", ["unfinished", "tampered"])
def test_unfinished_or_tampered_folders_are_not_adopted_and_say_why(workdir, damage):
    registry = Registry()
    copy_shipped(registry.root, "cheetah-run-any")
    folder = registry.root / "cheetah-run-any" / "v1"
    if damage == "unfinished":
        meta = json.loads((folder / "metadata.json").read_text())
        (folder / "metadata.json").write_text(json.dumps({**meta, "complete": False}))
        why = "marks it neither complete nor kept"
    else:
        with open(folder / "weights.safetensors", "r+b") as weights:
            weights.seek(1000)
            weights.write(b"\0" * 8)
        why = "fails verification: weights.safetensors: sha256 mismatch"
    assert registry.unindexed() == [folder]
    with pytest.raises(UserError) as error:
        registry.resolve("checkpoints/cheetah-run-any/v1")
    assert why in str(error.value) and "interrupted" not in str(error.value)
    assert "reindex" in str(error.value)

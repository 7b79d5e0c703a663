"""The skills committed under checkpoints/: verified, indexable, and fine-tunable by path."""

import json
import shutil
from pathlib import Path

import pytest

from skilltransfer.cli import main
from skilltransfer.errors import UserError
from skilltransfer.registry import Registry

SHIPPED = Path(__file__).resolve().parent.parent / "checkpoints"
# skill folder -> (its version folder, the broad task it was trained on, a target of its family)
AGENT = ["agent.double_q=true", "agent.svgd_space=pretanh", "agent.tau=0.005"]
SKILLS = {
    "cheetah-run-any": ("v1", "cheetah_run_any", "cheetah_run_backward"),
    "walker-run-any": ("v1", "walker_run_any", "walker_run_backward"),
    "quadruped-run-any": ("v1", "quadruped_run_any", "quadruped_goal_wall"),
    # v2: 120k steps (v1, not shipped) continued to 240k with `pretrain resume=`
    "quadruped-walk-away": ("v2", "quadruped_walk_away", "quadruped_goal_wall"),
}


@pytest.mark.parametrize("name", sorted(SKILLS))
def test_a_shipped_skill_finetunes_by_path(name, workdir, capsys):
    version, trained_on, target = SKILLS[name]
    folder = SHIPPED / name / version
    meta = json.loads((folder / "metadata.json").read_text())
    assert meta["task"] == trained_on and meta["complete"] is True
    argv = ["finetune", "--from", str(folder), f"task={target}", "hydra.run.dir=ft"]
    tiny = ["steps=40", "train.min_replay=20", "eval.interval=40", "eval.episodes=1"]
    tiny += AGENT  # the settings the skill was trained and measured with (docs/results.md)
    assert main([*argv, *tiny, "rollouts.eval=false"]) == 0
    child = Registry().resolve(target)  # the workdir's own registry: the shipped one untouched
    assert child.metadata["parent"] == str(folder)
    assert json.loads((workdir / "ft" / "run.json").read_text())["source"] == str(folder)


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
        why = "does not mark it complete"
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

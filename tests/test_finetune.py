"""finetune --from: spec checks before training, weights copied, lineage recorded."""

import json

import pytest
import torch
from omegaconf import OmegaConf

from skilltransfer.cli import main
from skilltransfer.registry import Registry
from skilltransfer.workflows.finetune import transfer_variant

TINY = [
    "steps=90",
    "train.min_replay=30",
    "eval.interval=60",
    "eval.episodes=1",
    "train.log_interval=30",
]


def test_finetune_records_parent_and_lineage(pretrained, capsys):
    argv = [
        "finetune",
        "--from",
        "base",
        "task=multigoal_single",
        "name=single",
        "hydra.run.dir=ft",
        *TINY,
    ]
    assert main(argv) == 0
    registry = Registry()
    child = registry.resolve("single")
    assert child.metadata["parent"] == "base@v1"
    assert [c.ref for c in registry.lineage("single")] == ["single@v1", "base@v1"]
    run = json.loads((pretrained / "ft" / "run.json").read_text())
    assert run["arm"] == "base@v1" and run["source"] == "base@v1"
    # target-task defaults (multigoal family: reward scale 0.1) apply, sizes are the source's
    assert child.metadata["config"]["agent"]["reward_scale"] == 0.1

    capsys.readouterr()
    assert main(["checkpoints", "lineage", "single"]) == 0
    out = capsys.readouterr().out
    assert "single@v1" in out and "base@v1" in out


def test_finetune_starts_from_the_source_weights(pretrained, monkeypatch):
    """With no updates (min_replay > steps) the saved sampler equals the source's."""
    argv = [
        "finetune",
        "--from",
        "base",
        "task=multigoal_single",
        "name=copy",
        "hydra.run.dir=ft",
        "steps=30",
        "train.min_replay=1000",
        "eval.episodes=1",
    ]
    assert main(argv) == 0
    registry = Registry()
    source, _ = registry.load("base")
    copied, _ = registry.load("copy")
    for key in source:
        if key.startswith("sampler/") or key.startswith("q/"):
            torch.testing.assert_close(source[key], copied[key])


@pytest.mark.parametrize("transfer", ["sampler", "q"])
def test_partial_transfer(pretrained, transfer):
    argv = [
        "finetune",
        "--from",
        "base",
        "task=multigoal",
        f"transfer={transfer}",
        "hydra.run.dir=ft",
        "steps=30",
        "train.min_replay=1000",
        "eval.episodes=1",
    ]
    assert main(argv) == 0
    registry = Registry()
    source, _ = registry.load("base@v1")
    result, _ = registry.load("multigoal")
    same = torch.equal(source["sampler/net.0.weight"], result["sampler/net.0.weight"])
    assert same == (transfer == "sampler")


def test_incompatible_checkpoint_refused_before_training(pretrained, capsys):
    argv = ["finetune", "--from", "base", "task=cheetah_run", "hydra.run.dir=bad"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert (
        "error: base@v1 is a multigoal skill (trained on multigoal) and cheetah_run is a cheetah "
        "task: their observations and actions differ; valid target tasks: multigoal, "
        "multigoal_single, multigoal_up" in err
    ), err
    assert len(err.splitlines()) == 1
    assert not (pretrained / "bad" / "metrics.csv").exists()


def test_finetune_user_errors(pretrained, capsys):
    assert main(["finetune", "task=multigoal"]) == 2
    assert "exactly one --from" in capsys.readouterr().err
    assert main(["finetune", "--from", "base"]) == 2
    assert "needs task=TASK" in capsys.readouterr().err
    assert main(["finetune", "--from", "base", "task=multigoal", "transfer=most"]) == 2
    assert "transfer=most is out of range; valid: one of all, sampler, q" in capsys.readouterr().err


def test_q_recentre_shifts_the_transferred_q_once(pretrained, capsys):
    argv = ["finetune", "--from", "base", "task=multigoal", "q_recentre=true"]
    assert (
        main([*argv, "hydra.run.dir=ft", "steps=30", "train.min_replay=20", "eval.episodes=1"]) == 0
    )
    run = json.loads((pretrained / "ft" / "run.json").read_text())
    shift = run["q_shift"]
    assert isinstance(shift, float) and shift != 0.0
    assert f"shifted the transferred Q by {shift:+.4g}" in capsys.readouterr().err
    # transfer=sampler copies no Q: refused in one line before anything trains
    assert main([*argv, "transfer=sampler", "hydra.run.dir=ft2"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "transfer=all or transfer=q" in err
    assert not (pretrained / "ft2" / "run.json").exists()


def test_transfer_variant_names_each_option_that_differs_from_plain_transfer():
    def cfg(**keys):
        agent = {"anneal_updates": 0, "sampler_delay": 0, **keys.pop("agent", {})}
        plain = {"transfer": "all", "q_recentre": False, "prefill_episodes": 0, "agent": agent}
        return OmegaConf.create({**plain, **keys})

    assert transfer_variant(cfg()) == []
    assert transfer_variant(cfg(q_recentre=True, agent={"sampler_delay": 5000})) == [
        "q_recentre",
        "sampler_delay=5000",
    ]
    assert transfer_variant(cfg(transfer="sampler", agent={"anneal_updates": 10})) == [
        "transfer=sampler",
        "anneal=10",
    ]


def test_a_resume_says_it_keeps_the_checkpoints_agent_settings(pretrained, capsys):
    capsys.readouterr()
    argv = ["pretrain", "resume=base", "steps=120", "hydra.run.dir=again", "eval.episodes=1"]
    assert main(argv) == 0
    assert "agent settings from base@v1: the same as the defaults here" in capsys.readouterr().err

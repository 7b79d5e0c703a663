"""Shared fixtures: a scratch working directory with its own registry, and a tiny skill."""

import pytest

from skilltransfer.cli import main
from skilltransfer.platform import choose_gl_backend

choose_gl_backend()  # as the CLI does: tests that import dm_control directly render headless


@pytest.fixture()
def workdir(tmp_path, monkeypatch):
    """cwd = a fresh folder, so the default registry (./checkpoints) and runs/ are private."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("SKILLTRANSFER_REGISTRY", raising=False)
    return tmp_path


@pytest.fixture()
def pretrained(workdir):
    """`base@v1`: a multigoal skill trained for 100 steps, in the workdir's registry."""
    argv = [
        "pretrain",
        "task=multigoal",
        "name=base",
        "hydra.run.dir=pre",
        "steps=100",
        "train.min_replay=40",
        "eval.interval=50",
        "eval.episodes=1",
    ]
    assert main(argv) == 0
    return workdir


@pytest.fixture(params=["reference", "fast"])
def agent_class(request):
    """Each SQL implementation in turn: a test of behaviour holds for both."""
    if request.param == "fast":
        from skilltransfer.agent.fast.agent import FastSQLAgent

        return FastSQLAgent
    from skilltransfer.agent.sql import SQLAgent

    return SQLAgent

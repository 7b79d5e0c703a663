"""Shared fixtures: a scratch working directory with its own registry, a tiny skill, and a
fresh clone of this repository's committed state."""

import shutil
import subprocess
import sys
from pathlib import Path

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


REPO = Path(__file__).resolve().parents[1]


@pytest.fixture()
def fresh_clone(tmp_path, monkeypatch) -> tuple[Path, str]:
    """(a `git clone` of this repository's committed HEAD, a python that imports the clone).

    The interpreter sees the clone and this environment's dependencies, but not the editable
    install of this tree (its finder lives in a .pth that a plain path does not run).
    """
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    monkeypatch.delenv("PYTHONPATH", raising=False)  # it would put this tree first
    monkeypatch.delenv("SKILLTRANSFER_REGISTRY", raising=False)
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True, timeout=120)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    deps = next(p for p in map(Path, sys.path) if p.name == "site-packages" and p.is_dir())
    site = next((venv / "lib").glob("python*/site-packages"))
    (site / "clone.pth").write_text(f"{clone}\n{deps}\n")
    python = str(venv / "bin" / "python")
    where = subprocess.run(
        [python, "-c", "import skilltransfer; print(skilltransfer.__file__)"],
        cwd=tmp_path, capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    assert where.startswith(str(clone)), where  # the clone's package, not this tree's
    return clone, python

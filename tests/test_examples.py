"""examples/ run as a user would run them: from an empty folder, and from a fresh clone."""

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = "examples/use_a_skill.py"


def run_example(script: Path, cwd: Path, env: dict | None = None) -> str:
    done = subprocess.run(
        [sys.executable, str(script), "--steps", "200", "--workdir", "work"],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def check_output(out: str, cwd: Path) -> None:
    lines = dict(line.split(":", 1) for line in out.splitlines() if ":" in line)
    assert out.startswith("trained example@v1: 200 env steps")
    assert "Policy(example@v1, task=multigoal, obs=2, act=2)" in out
    dm_returns = lines["dm_env returns"].strip(" []").split(", ")
    assert len(dm_returns) == 3
    if "gymnasium return" in lines:  # the same first episode through Gymnasium
        assert lines["gymnasium return"].strip() == dm_returns[0]
    assert (cwd / "work" / "checkpoints" / "example" / "v1").is_dir()
    assert not (cwd / "checkpoints").exists()  # its own registry, nothing in ./checkpoints


def test_example_runs_from_an_empty_folder(tmp_path):
    check_output(run_example(REPO / EXAMPLE, tmp_path), tmp_path)


@pytest.mark.slow
def test_example_runs_from_a_fresh_clone(tmp_path, fresh_clone):
    """The committed example against the committed code of a fresh clone (not this tree)."""
    clone, python = fresh_clone
    done = subprocess.run(
        [python, EXAMPLE, "--steps", "200", "--workdir", str(tmp_path / "work")],
        cwd=clone, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    check_output(done.stdout, tmp_path)

"""examples/ run as a user would run them: from an empty folder, and from a fresh clone."""

import shutil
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
def test_example_runs_from_a_fresh_clone(tmp_path):
    """The committed example against the committed code of a fresh clone (not this tree)."""
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout")
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True, timeout=120)
    # A bare interpreter that sees the clone and this environment's dependencies, but not the
    # editable install of this tree (its finder lives in a .pth that a plain path does not run).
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
    done = subprocess.run(
        [python, EXAMPLE, "--steps", "200", "--workdir", str(tmp_path / "work")],
        cwd=clone, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    check_output(done.stdout, tmp_path)

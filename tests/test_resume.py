"""A pretrain killed with SIGKILL resumes from its last periodic save and finishes."""

import os
import signal
import subprocess
import sys
import time

from skilltransfer.cli import main
from skilltransfer.registry import Registry

ARGS = [
    "task=multigoal",
    "steps=400",
    "train.min_replay=50",
    "train.save_interval=100",
    "eval.interval=100",
    "eval.episodes=1",
    "train.log_interval=50",
    "threads=1",
]


def test_killed_pretrain_resumes_step_count_and_optimiser(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("SKILLTRANSFER_REGISTRY", raising=False)
    proc = subprocess.Popen(
        [sys.executable, "-m", "skilltransfer.cli", "pretrain", *ARGS, "hydra.run.dir=run1"],
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    deadline = time.time() + 120
    for line in proc.stderr:
        if "saved multigoal@v1 at step 200" in line or time.time() > deadline:
            break
    proc.send_signal(signal.SIGKILL)
    proc.wait()

    registry = Registry()
    crashed = registry.resolve("multigoal")
    meta = crashed.metadata
    assert meta["complete"] is False and meta["env_steps"] in (200, 300)
    verified = registry.verify()  # the periodic save is whole: every file hashes right
    assert [(c.ref, problems) for c, problems in verified] == [(crashed.ref, [])]

    assert main(["pretrain", "resume=multigoal", "hydra.run.dir=run2"]) == 0
    tensors, done = registry.load("multigoal")
    assert done.version == 1 and done.metadata["complete"] is True
    assert done.metadata["env_steps"] == 400
    # updates start once min_replay (50) transitions are stored, i.e. at the 50th step; the
    # resumed run continues the count and refills its fresh buffer the same way
    assert meta["updates"] == meta["env_steps"] - 49
    expected = meta["updates"] + (400 - meta["env_steps"] - 49)
    assert done.metadata["updates"] == expected
    assert int(tensors["q_optim/0/step"]) == expected
    steps = [row["env_steps"] for row in done.metadata["eval_returns"]]
    assert steps == [0, 100, 200, 300, 400]
    evals = (tmp_path / "run2" / "eval.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in evals] == steps

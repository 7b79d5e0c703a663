"""A pretrain killed with SIGKILL resumes from its last periodic save and finishes."""

import os
import signal
import subprocess
import sys
import time

import pytest
import torch

from skilltransfer.cli import main
from skilltransfer.errors import UserError
from skilltransfer.registry import Registry
from skilltransfer.replay_buffer import header_metadata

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


def saved_steps(run_dir) -> str:
    """The env_steps recorded in a run folder's saved replay buffer."""
    return header_metadata((run_dir / "replay.safetensors").read_bytes())["env_steps"]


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
    # resumed run continues the count with the buffer saved beside the checkpoint, so it
    # updates from its first step, unless the kill came between the checkpoint's save and its
    # buffer's (then the buffer on disk is the previous save's, and the run refills 50 first)
    assert meta["updates"] == meta["env_steps"] - 49
    refill = 0 if saved_steps(tmp_path / "run1") == str(meta["env_steps"]) else 49
    expected = meta["updates"] + (400 - meta["env_steps"] - refill)
    assert done.metadata["updates"] == expected
    assert int(tensors["q_optim/0/step"]) == expected
    steps = [row["env_steps"] for row in done.metadata["eval_returns"]]
    assert steps == [0, 100, 200, 300, 400]
    evals = (tmp_path / "run2" / "eval.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in evals] == steps


@pytest.mark.slow  # ~9 s; the killed-pretrain resume test stays in the default suite
def test_resume_continues_with_the_saved_buffer_or_says_why_it_refills(
    tmp_path, monkeypatch, capfd
):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("SKILLTRANSFER_REGISTRY", raising=False)
    short = [a for a in ARGS if not a.startswith("steps=")]
    assert main(["pretrain", *short, "steps=200", "name=kept", "hydra.run.dir=a"]) == 0
    assert main(["pretrain", *short, "steps=200", "name=lost", "hydra.run.dir=b"]) == 0
    (tmp_path / "b" / "replay.safetensors").unlink()
    capfd.readouterr()
    registry = Registry()
    for name, run in (("kept", "a2"), ("lost", "b2")):
        assert main(["pretrain", f"resume={name}", "steps=300", f"hydra.run.dir={run}"]) == 0
    log = capfd.readouterr().err
    assert (
        f"replay buffer restored: 200 transitions from {tmp_path / 'a' / 'replay.safetensors'}"
        in log
    )
    assert "replay buffer not restored (replay.safetensors is missing): refilling 50" in log
    # 151 updates in the first 200 steps; then 100 more with the buffer, 51 after a refill
    assert registry.resolve("kept@v2").metadata["updates"] == 151 + 100
    assert registry.resolve("lost@v2").metadata["updates"] == 151 + 51
    # the resumed runs saved their own buffers, in their own folders; the first ones are intact
    assert saved_steps(tmp_path / "a2") == "300"
    assert saved_steps(tmp_path / "a") == "200"


def test_resume_names_its_run_folder_after_the_resumed_task(workdir):
    """Without task=, a resume's default run folder carries the checkpoint's task, not the
    default task's name."""
    tiny = [a for a in ARGS if not a.startswith(("task=", "steps="))]
    assert main(["pretrain", "task=multigoal_single", "steps=100", *tiny]) == 0
    assert main(["pretrain", "resume=multigoal_single", "steps=150", *tiny]) == 0
    folders = sorted(p.name for p in (workdir / "runs").iterdir())
    assert len(folders) == 2 and all(f.endswith("_pretrain_multigoal_single") for f in folders)
    assert Registry("checkpoints").resolve("multigoal_single").metadata["env_steps"] == 150


def test_kept_saves_stay_as_milestones_and_the_run_goes_on_in_new_versions(workdir, capfd):
    """train.keep_interval: the save at each multiple stays as it is (never replaced, resumed
    only into a new version); the run's later saves go to the next version."""
    args = [a for a in ARGS if not a.startswith("steps=")]
    assert main(["pretrain", *args, "steps=400", "train.keep_interval=200", "name=m"]) == 0
    registry = Registry("checkpoints")
    kept, last = registry.resolve("m@v1").metadata, registry.resolve("m@v2").metadata
    assert (kept["env_steps"], kept["kept"], kept["complete"]) == (200, True, False)
    assert (last["env_steps"], last["complete"], last["resumed_from"]) == (400, True, "m@v1")
    assert "kept m@v1 at step 200; going on as a new version" in capfd.readouterr().err
    assert [c.ref for c in registry.list()] == ["m@v1", "m@v2"]

    with pytest.raises(UserError, match="m@v1 is a finished or kept checkpoint"):
        registry.save("m", {"x": torch.zeros(1)}, kept, version=1)
    # resuming the milestone writes a new version; the milestone keeps its step count
    assert main(["pretrain", "resume=m@v1", "steps=300", "hydra.run.dir=again"]) == 0
    again = registry.resolve("m@v3").metadata
    assert (again["env_steps"], again["resumed_from"]) == (300, "m@v1")
    assert registry.resolve("m@v1").metadata["env_steps"] == 200

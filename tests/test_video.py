"""Videos: `evaluate video=true` films the evaluated episodes, training's `video.interval` one
evaluation episode every N steps, and a MuJoCo task renders offscreen; each file is read back
with imageio-ffmpeg and its frames counted."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from skilltransfer.cli import main

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
REPO = Path(__file__).resolve().parent.parent
TINY = ["agent.hidden=[16,16]", "threads=1", "train.min_replay=40", "eval.episodes=1"]


def frames_in(path: Path) -> tuple[int, tuple[int, int]]:
    """(frames decoded, (width, height)) of an mp4."""
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    return sum(1 for _ in reader), tuple(meta["size"])


def test_evaluate_films_every_evaluated_episode(pretrained, capsys):
    argv = ["evaluate", "--from", "base", "episodes=3", "video=true", "hydra.run.dir=ev"]
    assert main([*argv, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    video = pretrained / "ev" / "video.mp4"
    expected = sum(length + 1 for length in summary["lengths"])  # each reset, then each step
    assert summary["video"]["frames"] == expected
    assert Path(summary["video"]["path"]).resolve() == video.resolve()
    assert frames_in(video) == (expected, (320, 240))
    assert not list((pretrained / "ev").glob(".*partial*"))


def test_training_films_one_evaluation_episode_every_interval(workdir, capsys):
    argv = ["pretrain", "task=multigoal", "steps=100", "video.interval=50", "hydra.run.dir=run"]
    assert main([*argv, *TINY, "eval.interval=100"]) == 0
    err = capsys.readouterr().err
    videos = sorted((workdir / "run" / "videos").iterdir())
    assert [v.name for v in videos] == ["step_100.mp4", "step_50.mp4"]
    for video in videos:
        count, size = frames_in(video)
        assert size == (320, 240) and 2 <= count <= 31  # multigoal: at most 30 steps + reset
        relative = video.relative_to(workdir)
        assert f"video at step {video.stem[5:]}: {relative} ({count} frames)" in err


def test_a_failed_episode_leaves_no_video(tmp_path):
    from skilltransfer.rollouts.video import Mp4Writer

    with pytest.raises(RuntimeError), Mp4Writer(tmp_path / "v.mp4", 32, 24, 10) as video:
        video.add(bytes(32 * 24 * 3))
        raise RuntimeError("the policy failed")
    assert list(tmp_path.iterdir()) == []


FILM_MUJOCO = textwrap.dedent(
    """
    import json, sys
    from dm_control import suite
    from skilltransfer.envs import NormalizedActions, ObservationFlattener
    from skilltransfer.episodes import run_episode
    from skilltransfer.rollouts.video import FilmedEnv, Mp4Writer, check_rendering, video_fps

    env = NormalizedActions(suite.load("cheetah", "run", task_kwargs={"random": 0,
                                                                      "time_limit": 0.05}))
    try:
        check_rendering(env)
    except Exception as error:
        print(f"{type(error).__name__}: {error}")
        sys.exit(77)
    flatten = ObservationFlattener(env.observation_spec())
    with Mp4Writer(sys.argv[1], 64, 48, video_fps(env)) as video:
        result = run_episode(FilmedEnv(env, video, 64, 48), flatten, lambda o: [0.5] * 6)
    print(json.dumps({"length": result.length, "frames": video.frames, "fps": video_fps(env)}))
    """
)


def test_a_mujoco_episode_is_filmed_offscreen(tmp_path):
    reasons = []
    for backend in ("egl", "osmesa"):
        done = subprocess.run(
            [sys.executable, "-c", FILM_MUJOCO, str(tmp_path / "cheetah.mp4")],
            cwd=REPO, env={**os.environ, "MUJOCO_GL": backend}, capture_output=True, text=True,
            timeout=120,
        )  # fmt: skip
        if done.returncode == 0:
            break
        reasons.append(f"{backend}: {(done.stdout + done.stderr).strip().splitlines()[-1:]}")
    else:
        pytest.skip("no offscreen GL backend: " + "; ".join(reasons))
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result == {"length": 5, "frames": 6, "fps": 100.0}  # real time: 0.01 s per step
    assert frames_in(tmp_path / "cheetah.mp4") == (6, (64, 48))


def test_a_resume_may_add_a_video_interval(workdir, capsys):
    """What a run reports is not what it computes: a resume takes video.interval as given."""
    argv = ["pretrain", "task=multigoal", "name=r", "eval.interval=60", *TINY]
    assert main([*argv, "steps=60", "hydra.run.dir=first"]) == 0
    resumed = ["pretrain", "resume=r", "steps=100", "video.interval=50", "hydra.run.dir=second"]
    assert main(resumed) == 0
    assert [v.name for v in (workdir / "second" / "videos").iterdir()] == ["step_100.mp4"]

"""Frames and mp4 files, the one way: `rollouts replay` re-renders logged states,
`evaluate video=true` films the evaluated episodes and training's `video.interval` films one
evaluation episode every N env steps.

A frame is MuJoCo's offscreen render of the physics (needs MUJOCO_GL=egl or osmesa), or for a
2-D point task (multigoal) a drawing. `Mp4Writer` streams frames to an H.264 mp4 through
imageio-ffmpeg's bundled ffmpeg and renames it into place only when it closes without error,
so a failure never leaves a partial video.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from skilltransfer.errors import UserError
from skilltransfer.rollouts.format import control_timestep

VIDEO_SIZE = (320, 240)  # width, height of evaluate's and training's videos


def render_frame(env: Any, width: int, height: int, camera: int = 0) -> np.ndarray:
    """An RGB frame of `env` now: its physics rendered, or drawn for a task without physics."""
    physics = getattr(env, "physics", None)
    if physics is None:
        return draw_plane(env.unwrapped, height, width)
    try:
        return physics.render(height=height, width=width, camera_id=camera)
    except Exception as error:  # dm_control raises several types when GL is missing
        raise UserError(
            f"cannot render ({type(error).__name__}: {error}); set MUJOCO_GL=egl or osmesa"
        ) from error


def video_fps(env: Any) -> float:
    """Real time: one frame per control timestep."""
    return 1.0 / control_timestep(getattr(env, "unwrapped", env))


def check_mp4(width: int, height: int) -> Any:
    """imageio_ffmpeg, once the size is one H.264 takes (a UserError if not, or if missing)."""
    if width % 2 or height % 2:
        raise UserError(f"video width and height must be even (H.264), got {width}x{height}")
    try:
        import imageio_ffmpeg
    except ImportError as error:
        raise UserError("writing mp4 needs imageio-ffmpeg: pip install imageio-ffmpeg") from error
    return imageio_ffmpeg


class Mp4Writer:
    """An H.264 mp4 written frame by frame (`add`), as a context manager: in place under its
    name once the block ends without an error, removed if it raised."""

    def __init__(self, path: str | Path, width: int, height: int, fps: float) -> None:
        if width % 2 or height % 2:
            raise UserError(f"video width and height must be even (H.264), got {width}x{height}")
        try:
            import imageio_ffmpeg
        except ImportError as error:
            raise UserError(
                "writing mp4 needs imageio-ffmpeg: pip install imageio-ffmpeg"
            ) from error
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.partial = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
        self.frames = 0
        self._writer = imageio_ffmpeg.write_frames(
            str(self.partial), (width, height), fps=fps, macro_block_size=2,
            ffmpeg_log_level="error",
        )  # fmt: skip
        self._writer.send(None)  # start ffmpeg

    def add(self, frame: np.ndarray) -> None:
        self._writer.send(np.ascontiguousarray(frame))
        self.frames += 1

    def __enter__(self) -> Mp4Writer:
        return self

    def __exit__(self, error_type: Any, *_: Any) -> None:
        self._writer.close()
        if error_type is None:
            os.replace(self.partial, self.path)
        else:
            self.partial.unlink(missing_ok=True)


class FilmedEnv:
    """`env` that adds a frame to `video` after every reset and step, so `run_episode` films
    an episode unchanged; every other attribute is the environment's."""

    def __init__(self, env: Any, video: Mp4Writer, width: int, height: int) -> None:
        self._env, self._video, self._size = env, video, (width, height)

    def reset(self) -> Any:
        timestep = self._env.reset()
        self._video.add(render_frame(self._env, *self._size))
        return timestep

    def step(self, action: Any) -> Any:
        timestep = self._env.step(action)
        self._video.add(render_frame(self._env, *self._size))
        return timestep

    def __getattr__(self, name: str) -> Any:
        return getattr(self._env, name)


def check_rendering(env: Any) -> None:
    """Render one frame now, so a missing GL backend stops a command before its work."""
    env.reset()
    render_frame(env, 32, 24)


def draw_plane(task: Any, height: int, width: int) -> np.ndarray:
    """A frame of a 2-D point task (multigoal): goals as rings, paying ones filled, the point."""
    frame = np.full((height, width, 3), 255, np.uint8)
    bound = float(task.bound)
    scale = (min(height, width) - 1) / (2 * bound)
    rows, cols = np.mgrid[0:height, 0:width]
    x = (cols - (width - 1) / 2) / scale
    y = ((height - 1) / 2 - rows) / scale
    for goal in task.cost_goals:
        distance = np.hypot(x - goal[0], y - goal[1])
        paying = any(np.allclose(goal, g) for g in task.paying_goals)
        inside = (
            distance < task.goal_radius if paying else np.abs(distance - task.goal_radius) < 0.08
        )
        frame[inside] = (80, 160, 80) if paying else (120, 120, 120)
    position = task._position
    frame[np.hypot(x - position[0], y - position[1]) < 0.25] = (200, 30, 30)
    return frame

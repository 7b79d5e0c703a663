"""Exact replay of logged physics states: `verify` re-steps them, `replay_video` re-renders them."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import dm_env
import numpy as np

from skilltransfer.errors import UserError
from skilltransfer.rollouts.format import (
    PHYSICS_TOPIC,
    RUN_METADATA,
    camera_id,
    join_state,
    model_fingerprint,
)
from skilltransfer.rollouts.reader import Episode, read_checked
from skilltransfer.rollouts.video import Mp4Writer, check_mp4, render_frame, video_fps

# Replay re-renders states; first it re-steps a few of them, and a log whose states do not
# follow the model's own dynamics this closely was recorded with another model.
REPLAY_CHECK_STEPS = 20
REPLAY_CHECK_TOLERANCE = 1e-4


def _env_for(metadata: dict, env_factory: Callable[[], Any] | None, path: Any) -> Any:
    if env_factory is not None:
        return env_factory()
    task, seed = metadata.get("task"), metadata.get("seed")
    if not task or not isinstance(task, str):
        raise UserError(f"{path} names no task in its {RUN_METADATA} metadata; pass env_factory")
    from skilltransfer.envs import make_env

    return make_env(task, seed if isinstance(seed, int) and not isinstance(seed, bool) else 0)


def _episodes_with_physics(
    path: Any, episode: int | None = None
) -> tuple[list[Episode], dict, list[Path]]:
    episodes, metadata, _, damaged = read_checked(path, one_run=True)
    if episode is not None:
        chosen = [e for e in episodes if e.episode == episode]
        if not chosen:
            numbers = ", ".join(str(e.episode) for e in episodes) or "none"
            raise UserError(f"episode {episode} is not in {path}; episodes: {numbers}")
        episodes = chosen
    episodes = [e for e in episodes if e.physics]
    if not episodes:
        raise UserError(
            f"{path} has no {PHYSICS_TOPIC} messages: replay needs a MuJoCo task's states"
        )
    diverged = {e.episode: step for e in episodes if (step := _first_non_finite(e)) is not None}
    if diverged:
        shown = ", ".join(f"episode {n} from step {step}" for n, step in list(diverged.items())[:3])
        raise UserError(
            f"{path} holds non-finite physics states ({shown}): the run diverged there, so "
            "those states cannot be replayed; the file is damaged for replay"
            + ("" if len(diverged) == len(episodes) else " (replay --episode N takes a clean one)")
        )
    return episodes, metadata, damaged


def _first_non_finite(episode: Episode) -> int | None:
    """The first step whose logged physics state holds a NaN or an infinity, or None."""
    for message in episode.physics:
        if not np.isfinite(join_state(message)).all():
            return int(message["step"])
    return None


def _check_model(physics: Any, metadata: dict, path: Any) -> None:
    """Refuse a file whose recorded model (sizes and joint names) is not the environment's."""
    recorded, ours = metadata.get("model"), model_fingerprint(physics) or {}
    if isinstance(recorded, dict) and recorded != ours:
        joints = recorded.get("joints")
        shown = ", ".join(map(str, joints[:4])) if isinstance(joints, list) else "?"
        raise UserError(
            f"{path} was recorded with another model (joints {shown}, ...) than task "
            f"{metadata.get('task')!r} builds ({', '.join(ours.get('joints', [])[:4])}, ...); "
            "refusing to replay it"
        )


def _transitions(env: Any, physics: Any, episodes: list[Episode], limit: int | None = None):
    """(episode, step, deviation) per logged transition: restore, step the action, compare."""
    size = int(np.prod(env.action_spec().shape))
    checked = 0
    for episode in episodes:
        states = {message["step"]: message for message in episode.physics}
        # A fresh episode resets the env's step counter, so its time limit falls as it did.
        env.reset()
        for step in episode.steps:
            index, action = step["step"], step["action"]
            if not action or index not in states or index + 1 not in states:
                continue
            if len(action) != size or any(a is None for a in action):
                raise UserError(
                    f"episode {episode.episode} step {index}: the logged action has "
                    f"{len(action)} numbers, not {size} finite ones: recorded for another task"
                )
            _restore(physics, states[index])
            timestep = env.step(np.asarray(action, dtype=np.float64))
            deviation = float(np.max(np.abs(physics.get_state() - join_state(states[index + 1]))))
            if timestep.last():
                env.reset()  # else the next step() would reset instead of stepping
            # NaN compares false with everything: a NaN state must count as the worst possible.
            yield episode.episode, index, deviation if np.isfinite(deviation) else float("inf")
            checked += 1
            if limit is not None and checked >= limit:
                return


def _restore(physics: Any, message: dict) -> None:
    """Put the physics exactly in a logged state.

    Physics.step() runs mj_step2 first and assumes mj_step1's quantities are current, so after
    set_state the forward dynamics must be recomputed (forward()) before stepping or rendering.
    """
    state = join_state(message)
    if state.shape != physics.get_state().shape:
        raise UserError(
            f"logged state has {state.size} numbers, the environment's has "
            f"{physics.get_state().size}: the file was recorded with another model"
        )
    physics.set_state(state)
    physics.data.time = message["time"]
    physics.forward()


def verify(
    path: str | Path,
    env_factory: Callable[[], dm_env.Environment] | None = None,
    tolerance: float = 1e-6,
) -> dict:
    """Replay every logged transition and report how far the physics strays from the log.

    For each step with a logged action: restore the logged state, `env.step(action)` (so the
    action maps to the task's bounds exactly as during logging), compare physics.get_state()
    with the next logged state. `env_factory()` returns the environment; by default
    `make_env(task, seed)` from the file's metadata. Returns max_deviation (largest absolute
    difference), steps (transitions compared), episodes, worst (episode, step), tolerance,
    damaged (files cut off, damaged or with an incomplete episode), ok (within tolerance and
    nothing damaged) and notes.
    """
    episodes, metadata, damaged = _episodes_with_physics(path)
    env = _env_for(metadata, env_factory, path)
    physics = getattr(env, "physics", None)
    if physics is None:
        raise UserError("the environment has no .physics: verify needs a MuJoCo task")
    if env_factory is None:
        _check_model(physics, metadata, path)
    notes = [
        f"episode {e.episode} incomplete: checked its {len(e.steps)} recovered steps"
        for e in episodes
        if not e.complete
    ]
    notes += [f"{file.name} is damaged or incomplete: verify fails" for file in damaged]
    max_deviation, compared, worst = 0.0, 0, None
    for number, index, deviation in _transitions(env, physics, episodes):
        compared += 1
        if worst is None or deviation > max_deviation:
            max_deviation, worst = deviation, {"episode": number, "step": index}
    if compared == 0:
        raise UserError(f"{path} has no step with both an action and the next state to compare")
    return {
        "max_deviation": max_deviation,
        "steps": compared,
        "episodes": len(episodes),
        "worst": worst,
        "tolerance": tolerance,
        "ok": max_deviation <= tolerance and not damaged,
        "damaged": [str(file) for file in damaged],
        "notes": notes,
    }


def replay_video(
    path: str | Path,
    out_mp4: str | Path,
    episode: int | None = None,
    camera: int | str = 0,
    width: int = 320,
    height: int = 240,
    fps: float | None = None,
    *,
    env_factory: Callable[[], dm_env.Environment] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Re-render logged states (set_state + forward + render) into an H.264 mp4.

    All episodes in order unless `episode` is given; `fps` defaults to real time (one frame per
    control timestep). `progress(frames_done, frames_total)` is called after every frame. Needs
    the imageio-ffmpeg package (it ships an ffmpeg binary) and an offscreen GL backend
    (MUJOCO_GL=egl or osmesa).
    """
    check_mp4(width, height)  # before reading the file: a bad size or no ffmpeg, in one line
    episodes, metadata, _ = _episodes_with_physics(path, episode)
    env = _env_for(metadata, env_factory, path)
    physics = getattr(env, "physics", None)
    if physics is None:
        raise UserError("the environment has no .physics: replay needs a MuJoCo task")
    camera_number = camera_id(physics.model, camera)
    if env_factory is None:
        _check_model(physics, metadata, path)
    for number, index, deviation in _transitions(env, physics, episodes, REPLAY_CHECK_STEPS):
        if deviation > REPLAY_CHECK_TOLERANCE:
            raise UserError(
                f"{path}: the logged states do not follow the dynamics of task "
                f"{metadata.get('task')!r} (deviation {deviation:.3g} at episode {number} step "
                f"{index}): recorded with another model, or modified; refusing to replay it"
            )
    fps = fps or video_fps(env)
    env.reset()
    total = sum(len(item.physics) for item in episodes)
    with Mp4Writer(out_mp4, width, height, fps) as video:
        for item in episodes:
            for message in item.physics:
                _restore(physics, message)
                video.add(render_frame(env, width, height, camera_number))
                if progress is not None:
                    progress(video.frames, total)
    return video.path

"""Writing rollouts: `RolloutLogger` buffers an episode in memory and writes it at its end.

Copies per step are cheap; encoding and writing happen at `end_episode`, so a process killed at
any moment loses at most the episode in flight.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import dm_env
import numpy as np
from mcap.writer import CompressionType, Writer

from skilltransfer.errors import UserError
from skilltransfer.rollouts.format import (
    CAMERA_TOPIC_PREFIX,
    CHUNK_SIZE,
    COMPRESSED_IMAGE_SCHEMA,
    EPISODE_SCHEMA,
    EPISODE_TOPIC,
    PHYSICS_SCHEMA,
    PHYSICS_TOPIC,
    RUN_METADATA,
    STEP_TOPIC,
    camera_id,
    camera_name,
    control_timestep,
    encode,
    physics_layout,
    run_record,
    split_state,
    step_schema,
    version,
)

log = logging.getLogger(__name__)


@dataclass
class _BufferedStep:
    """What `add_step` keeps: copies, encoded only at `end_episode` to keep the step cheap."""

    step_type: int
    reward: float
    discount: float
    observation: dict[str, np.ndarray]
    action: np.ndarray | None
    state: np.ndarray | None  # physics.get_state(), qpos + qvel + act (+ plugin state)
    time: float
    frames: dict[str, bytes]  # camera name -> JPEG


class RolloutLogger:
    """Logs episodes to MCAP files in `directory`.

    Call `begin_episode`, then `add_step(timestep, action)` right after every reset()/step()
    with the action the agent takes next (None at the last step), then `end_episode`, which
    writes the episode and returns its file. `close()` (or leaving a `with` block) finishes the
    open file; an episode begun but not ended is dropped.

    `run_metadata` (task, seed, checkpoint, config, ...) goes into each file's
    `skilltransfer.run` metadata record, with the package version and git revision added.
    `env` is read after every step for its physics state (MuJoCo tasks) and rendered when
    `render=True`; `cameras` are MuJoCo camera ids or names.

    `episodes_per_file=1` (the default) writes one complete, indexed file per episode. A larger
    value keeps a file open across episodes, flushing a chunk at every episode end; a new file
    also starts whenever the tag changes, so that episode numbers stay unique within a file.
    """

    def __init__(
        self,
        directory: str | Path,
        run_metadata: dict,
        *,
        env: dm_env.Environment | None = None,
        render: bool = False,
        cameras: tuple[int | str, ...] = (0,),
        width: int = 320,
        height: int = 240,
        prefix: str = "rollout",
        episodes_per_file: int = 1,
    ) -> None:
        if episodes_per_file < 1:
            raise ValueError(f"episodes_per_file must be at least 1, got {episodes_per_file}")
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.prefix = prefix
        self.episodes_per_file = episodes_per_file
        self._physics = getattr(env, "physics", None) if env is not None else None
        self._step_ns = int(round(control_timestep(env) * 1e9))
        self._metadata = run_record(run_metadata, env)
        self._width, self._height = width, height
        self._cameras: dict[str, int] = {}
        if render:
            self._cameras = self._resolve_cameras(cameras)
            self._check_rendering()

        self._episode: int | None = None
        self._tag = "eval"
        self._steps: list[_BufferedStep] = []
        self._last_log_time = 0
        # The open file, when episodes_per_file > 1 keeps one between episodes.
        self._file: _RolloutFile | None = None

    # -- the training loop's calls --------------------------------------------------------------
    def begin_episode(self, episode: int, tag: str = "eval") -> None:
        """Start buffering episode number `episode`; `tag` is 'eval' or 'train'."""
        if self._episode is not None:
            raise RuntimeError(
                f"begin_episode({episode}) while episode {self._episode} is still open; "
                "call end_episode first"
            )
        if tag not in ("eval", "train"):
            raise ValueError(f"tag must be 'eval' or 'train', got {tag!r}")
        if self._file is not None and (tag != self._file.tag or episode in self._file.episodes):
            self._close_file()
        if self._file is None and self._path_for(tag, episode).exists():
            # Checked here too, so the mistake shows before an episode's worth of work.
            raise UserError(
                f"{self._path_for(tag, episode)} already exists; log to a new directory or use "
                "another prefix"
            )
        self._episode, self._tag = int(episode), tag
        self._steps = []

    def add_step(self, timestep: dm_env.TimeStep, action: np.ndarray | None) -> None:
        """Buffer one TimeStep, the action taken after it, and the physics state it left."""
        if self._episode is None:
            raise RuntimeError("add_step before begin_episode")
        observation = timestep.observation
        if not isinstance(observation, Mapping):
            observation = {"observation": observation}
        physics = self._physics
        self._steps.append(
            _BufferedStep(
                step_type=int(timestep.step_type),
                reward=0.0 if timestep.reward is None else float(timestep.reward),
                discount=1.0 if timestep.discount is None else float(timestep.discount),
                observation={k: np.array(v, dtype=np.float64) for k, v in observation.items()},
                action=None if action is None else np.array(action, dtype=np.float64),
                state=None if physics is None else physics.get_state(),
                time=0.0 if physics is None else float(physics.data.time),
                frames={name: self._render_jpeg(cam) for name, cam in self._cameras.items()},
            )
        )

    def end_episode(self) -> Path:
        """Encode and write the buffered episode; return the file that holds it."""
        if self._episode is None:
            raise RuntimeError("end_episode before begin_episode")
        if not self._steps:
            raise RuntimeError(f"end_episode for episode {self._episode} with no steps added")
        try:
            if self._file is None:
                self._file = self._open_file()
            # Strictly after the previous episode, so log times rise through a file.
            start = max(time.time_ns(), self._last_log_time + 1)
            self._last_log_time = self._file.write_episode(
                self._episode, self._tag, self._steps, start, self._step_ns
            )
            path = self._file.path
            self._episode, self._steps = None, []
            if len(self._file.episodes) >= self.episodes_per_file:
                self._close_file()
        except OSError as error:  # a full disk, a quota, an unplugged drive
            self._abandon_file()
            reason = error.strerror or str(error)
            raise UserError(
                f"cannot write rollouts in {self.directory}: {reason}; episodes already in "
                "finished files are kept, the one being written is removed"
            ) from None
        return path

    def close(self) -> None:
        """Finish the open file (writing its index); drops an episode begun but not ended."""
        if self._episode is not None:
            log.warning(
                "RolloutLogger closed during episode %d: its %d steps are not written",
                self._episode,
                len(self._steps),
            )
            self._episode, self._steps = None, []
        self._close_file()

    def __enter__(self) -> RolloutLogger:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- files ---------------------------------------------------------------------------------
    def _path_for(self, tag: str, episode: int) -> Path:
        return self.directory / f"{self.prefix}_{tag}_{episode:06d}.mcap"

    def _open_file(self) -> _RolloutFile:
        assert self._episode is not None, "begin_episode first"
        path = self._path_for(self._tag, self._episode)
        observation_names = list(self._steps[0].observation)
        return _RolloutFile(
            path,
            self._tag,
            self._metadata,
            observation_names,
            physics_layout=physics_layout(self._physics),
            cameras=list(self._cameras),
        )

    def _close_file(self) -> None:
        if self._file is not None:
            self._file.finish()
            self._file = None

    def _abandon_file(self) -> None:
        """After a failed write: drop the episode, and the file unless it holds earlier ones."""
        self._episode, self._steps = None, []
        file, self._file = self._file, None
        if file is not None:
            file.abandon(keep=bool(file.episodes))

    # -- rendering -----------------------------------------------------------------------------
    def _resolve_cameras(self, cameras: tuple[int | str, ...]) -> dict[str, int]:
        if self._physics is None:
            raise ValueError("render=True needs an env with .physics (a MuJoCo task)")
        model = self._physics.model
        resolved = {}
        for camera in cameras:
            number = camera_id(model, camera)
            resolved[camera_name(model, number)] = number
        return resolved

    def _check_rendering(self) -> None:
        # Fail at construction, not in the middle of training.
        try:
            self._render_jpeg(next(iter(self._cameras.values())))
        except Exception as error:  # dm_control raises several types when GL is missing
            raise UserError(
                f"cannot render rollouts ({type(error).__name__}: {error}); set MUJOCO_GL=egl "
                "or osmesa before dm_control is imported"
            ) from error

    def _render_jpeg(self, camera_id: int) -> bytes:
        assert self._physics is not None, "rendering needs the environment's physics"
        frame = self._physics.render(height=self._height, width=self._width, camera_id=camera_id)
        return encode_jpeg(frame)


class _RolloutFile:
    """One open MCAP file: schemas and channels registered, episodes appended one by one."""

    def __init__(
        self,
        path: Path,
        tag: str,
        metadata: dict[str, str],
        observation_names: list[str],
        physics_layout: tuple[int, ...] | None,
        cameras: list[str],
    ) -> None:
        if path.exists():
            raise UserError(f"{path} already exists; log to a new directory or use another prefix")
        self.path, self.tag = path, tag
        self.episodes: list[int] = []
        self._physics_layout = physics_layout
        # "x": never overwrite, even a file that appeared since the check above.
        self._stream: BinaryIO = open(path, "xb")  # noqa: SIM115 (closed in finish/abandon)
        self._writer = Writer(self._stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"skilltransfer {version()}")
        self._writer.add_metadata(RUN_METADATA, metadata)

        def channel(topic: str, schema_name: str, schema: dict) -> int:
            schema_id = self._writer.register_schema(
                schema_name, "jsonschema", json.dumps(schema).encode()
            )
            return self._writer.register_channel(topic, "json", schema_id)

        steps = step_schema(observation_names)
        self._step_channel = channel(STEP_TOPIC, "skilltransfer.RolloutStep", steps)
        self._episode_channel = channel(
            EPISODE_TOPIC, "skilltransfer.RolloutEpisode", EPISODE_SCHEMA
        )
        self._physics_channel = None
        if physics_layout is not None:
            self._physics_channel = channel(
                PHYSICS_TOPIC, "skilltransfer.PhysicsState", PHYSICS_SCHEMA
            )
        self._camera_channels = {
            name: channel(
                CAMERA_TOPIC_PREFIX + name, "foxglove.CompressedImage", COMPRESSED_IMAGE_SCHEMA
            )
            for name in cameras
        }

    def write_episode(
        self, episode: int, tag: str, steps: list[_BufferedStep], start_ns: int, step_ns: int
    ) -> int:
        """Append one episode and flush it to the OS; return the last log time used."""
        add = self._writer.add_message
        log_time = start_ns
        episode_return = 0.0
        for index, step in enumerate(steps):
            log_time = start_ns + index * step_ns
            for name, jpeg in step.frames.items():
                image = _image_message(name, jpeg, log_time)
                add(self._camera_channels[name], log_time, image, log_time)
            is_first = step.step_type == dm_env.StepType.FIRST
            is_last = step.step_type == dm_env.StepType.LAST
            if not is_first:
                episode_return += step.reward
            message = {
                "episode": episode,
                "tag": tag,
                "step": index,
                "is_first": is_first,
                "is_last": is_last,
                "is_terminal": is_last and step.discount == 0.0,
                "observation": {k: v.reshape(-1).tolist() for k, v in step.observation.items()},
                "action": [] if step.action is None else step.action.reshape(-1).tolist(),
                "reward": step.reward,
                "discount": step.discount,
            }
            add(self._step_channel, log_time, encode(message), log_time)
            layout = self._physics_layout
            if self._physics_channel is not None and step.state is not None and layout:
                physics: dict[str, Any] = {"episode": episode, "step": index, "time": step.time}
                physics.update(split_state(step.state, layout))
                add(self._physics_channel, log_time, encode(physics), log_time)
        last = steps[-1]
        summary = {
            "episode": episode,
            "tag": tag,
            "return": episode_return,
            "length": len(steps) - 1,
            "terminal": last.step_type == dm_env.StepType.LAST and last.discount == 0.0,
        }
        add(self._episode_channel, log_time, encode(summary), log_time)
        # Closes the chunk and hands it to the OS: it survives the process being killed.
        self._writer.flush()
        self.episodes.append(episode)
        return log_time

    def finish(self) -> None:
        try:
            self._writer.finish()
        finally:
            self._stream.close()

    def abandon(self, keep: bool) -> None:
        """Close without finishing; delete the file unless `keep` (earlier episodes in it).

        A kept file ends with a cut, from which the reader recovers every complete episode.
        """
        with contextlib.suppress(OSError):
            self._stream.close()
        if not keep:
            self.path.unlink(missing_ok=True)


def _image_message(frame_id: str, jpeg: bytes, log_time: int) -> bytes:
    return encode(
        {
            "timestamp": {"sec": log_time // 1_000_000_000, "nsec": log_time % 1_000_000_000},
            "frame_id": frame_id,
            "data": base64.b64encode(jpeg).decode("ascii"),
            "format": "jpeg",
        }
    )


def encode_jpeg(frame: np.ndarray, quality: int = 90) -> bytes:
    """An RGB uint8 frame (H, W, 3) as JPEG bytes (needs Pillow)."""
    try:
        from PIL import Image
    except ImportError as error:
        raise UserError(
            "rendering rollouts needs Pillow for JPEG encoding: pip install pillow"
        ) from error
    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(frame)).save(buffer, format="JPEG", quality=quality)
    return buffer.getvalue()

"""Rollouts as MCAP files: write them during training, read them back, check and replay them.

The format is described in docs/rollouts.md. In short: JSON messages with JSON schemas (the
conventions Foxglove reads), zstd chunks, one file per episode by default
(`<prefix>_<tag>_<episode:06d>.mcap`), and a `skilltransfer.run` metadata record in every file.

- `RolloutLogger` buffers an episode in memory (cheap copies per step) and encodes and writes it
  at `end_episode`, so a process killed at any moment loses at most the episode in flight.
- `read_rollouts` reads a file or a directory of files and recovers every complete episode from
  a file that was cut off (a killed writer, a full disk, a partial copy).
- `info` summarizes files; `verify` restores each logged physics state, applies the logged
  action and compares with the next logged state; `replay_video` re-renders logged states.
"""

from __future__ import annotations

import base64
import io
import json
import logging
import os
import struct
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import dm_env
import numpy as np
import zstandard
from mcap.exceptions import InvalidMagic, McapError, RecordLengthLimitExceeded
from mcap.records import Channel, Footer, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from skilltransfer.errors import UserError

log = logging.getLogger(__name__)

FORMAT = "skilltransfer.rollouts/1"
RUN_METADATA = "skilltransfer.run"
STEP_TOPIC = "/rollout/step"
EPISODE_TOPIC = "/rollout/episode"
PHYSICS_TOPIC = "/rollout/physics"
CAMERA_TOPIC_PREFIX = "/camera/"
MCAP_MAGIC = b"\x89MCAP0\r\n"
# Log times are synthetic: episode start (wall clock) + step * control timestep, so that Foxglove
# plays an episode at simulated speed. Tasks without a control timestep get this one.
DEFAULT_STEP_SECONDS = 0.05
# A chunk is the unit of recovery and of compression; 1 MiB holds ~1000 cheetah steps.
CHUNK_SIZE = 1024 * 1024

# Exceptions a damaged or cut-off MCAP stream raises while being read record by record: the
# mcap package's own, short reads that fail to unpack, bad zstd frames, CRC and UTF-8 errors.
_DAMAGE = (McapError, ValueError, struct.error, EOFError, zstandard.ZstdError, MemoryError)


# ---------------------------------------------------------------------------------------------
# Schemas
# ---------------------------------------------------------------------------------------------

_NUMBERS = {"type": "array", "items": {"type": "number"}}


def _step_schema(observation_names: Iterable[str]) -> dict:
    # Observation names are spelled out (not additionalProperties) so Foxglove offers message
    # paths such as /rollout/step.observation.position[0].
    return {
        "title": "skilltransfer.RolloutStep",
        "description": "One dm_env TimeStep and the action the agent took after it",
        "type": "object",
        "properties": {
            "episode": {"type": "integer"},
            "tag": {"type": "string", "description": "'eval' or 'train'"},
            "step": {"type": "integer", "description": "0 at the episode's first TimeStep"},
            "is_first": {"type": "boolean"},
            "is_last": {"type": "boolean"},
            "is_terminal": {"type": "boolean", "description": "is_last with discount 0"},
            "observation": {
                "type": "object",
                "properties": {name: _NUMBERS for name in observation_names},
            },
            "action": {
                **_NUMBERS,
                "description": "action taken after this TimeStep, in [-1, 1]; [] at the last",
            },
            "reward": {"type": "number", "description": "0.0 at the first step (dm_env: None)"},
            "discount": {"type": "number", "description": "1.0 at the first step (dm_env: None)"},
        },
        "required": [
            "episode", "tag", "step", "is_first", "is_last", "is_terminal",
            "observation", "action", "reward", "discount",
        ],
    }  # fmt: skip


EPISODE_SCHEMA = {
    "title": "skilltransfer.RolloutEpisode",
    "description": "Written after an episode's last step: its presence marks the episode complete",
    "type": "object",
    "properties": {
        "episode": {"type": "integer"},
        "tag": {"type": "string"},
        "return": {"type": "number", "description": "sum of the step rewards"},
        "length": {"type": "integer", "description": "actions taken: TimeSteps - 1"},
        "terminal": {"type": "boolean", "description": "ended with discount 0"},
    },
    "required": ["episode", "tag", "return", "length", "terminal"],
}

PHYSICS_SCHEMA = {
    "title": "skilltransfer.PhysicsState",
    "description": "MuJoCo state after a TimeStep; set_state(qpos+qvel+act) restores it",
    "type": "object",
    "properties": {
        "episode": {"type": "integer"},
        "step": {"type": "integer"},
        "time": {"type": "number", "description": "physics.data.time, seconds"},
        "qpos": _NUMBERS,
        "qvel": _NUMBERS,
        "act": _NUMBERS,
        "plugin_state": {**_NUMBERS, "description": "only for models with plugins"},
    },
    "required": ["episode", "step", "time", "qpos", "qvel", "act"],
}

# The fields of Foxglove's foxglove.CompressedImage, so its Image panel shows the frames.
COMPRESSED_IMAGE_SCHEMA = {
    "title": "foxglove.CompressedImage",
    "description": "A compressed image",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "frame_id": {"type": "string"},
        "data": {"type": "string", "contentEncoding": "base64"},
        "format": {"type": "string"},
    },
}


# ---------------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------------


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
        self._step_ns = int(round(_control_timestep(env) * 1e9))
        self._metadata = _run_metadata(run_metadata, env)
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
        path = self._path_for(self._tag, self._episode)
        observation_names = list(self._steps[0].observation)
        return _RolloutFile(
            path,
            self._tag,
            self._metadata,
            observation_names,
            physics_layout=_physics_layout(self._physics),
            cameras=list(self._cameras),
        )

    def _close_file(self) -> None:
        if self._file is not None:
            self._file.finish()
            self._file = None

    # -- rendering -----------------------------------------------------------------------------
    def _resolve_cameras(self, cameras: tuple[int | str, ...]) -> dict[str, int]:
        if self._physics is None:
            raise ValueError("render=True needs an env with .physics (a MuJoCo task)")
        model = self._physics.model
        resolved = {}
        for camera in cameras:
            camera_id = _camera_id(model, camera)
            resolved[_camera_name(model, camera_id)] = camera_id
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
        self._stream: BinaryIO = open(path, "wb")  # noqa: SIM115 (closed in finish)
        self._writer = Writer(self._stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"skilltransfer {_version()}")
        self._writer.add_metadata(RUN_METADATA, metadata)

        def channel(topic: str, schema_name: str, schema: dict) -> int:
            schema_id = self._writer.register_schema(
                schema_name, "jsonschema", json.dumps(schema).encode()
            )
            return self._writer.register_channel(topic, "json", schema_id)

        step_schema = _step_schema(observation_names)
        self._step_channel = channel(STEP_TOPIC, "skilltransfer.RolloutStep", step_schema)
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
            add(self._step_channel, log_time, _encode(message), log_time)
            if self._physics_channel is not None and step.state is not None:
                physics = {"episode": episode, "step": index, "time": step.time}
                physics.update(_split_state(step.state, self._physics_layout))
                add(self._physics_channel, log_time, _encode(physics), log_time)
        last = steps[-1]
        summary = {
            "episode": episode,
            "tag": tag,
            "return": episode_return,
            "length": len(steps) - 1,
            "terminal": last.step_type == dm_env.StepType.LAST and last.discount == 0.0,
        }
        add(self._episode_channel, log_time, _encode(summary), log_time)
        # Closes the chunk and hands it to the OS: it survives the process being killed.
        self._writer.flush()
        self.episodes.append(episode)
        return log_time

    def finish(self) -> None:
        try:
            self._writer.finish()
        finally:
            self._stream.close()


def _encode(message: dict) -> bytes:
    try:
        return json.dumps(message, separators=(",", ":"), allow_nan=False).encode()
    except ValueError:
        # NaN or infinity somewhere (a diverged policy): JSON has no such numbers, so they
        # become null rather than invalid JSON that Foxglove and JSON.parse reject.
        return json.dumps(_finite_or_none(message), separators=(",", ":")).encode()


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    return value


def _image_message(frame_id: str, jpeg: bytes, log_time: int) -> bytes:
    return _encode(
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


def _physics_layout(physics: Any) -> tuple[int, ...] | None:
    """Sizes of qpos, qvel, act (and plugin_state) inside physics.get_state()."""
    if physics is None:
        return None
    model = physics.model
    layout = (model.nq, model.nv, model.na)
    if getattr(model, "nplugin", 0) > 0:
        layout += (physics.data.plugin_state.size,)
    return layout


_STATE_FIELDS = ("qpos", "qvel", "act", "plugin_state")


def _split_state(state: np.ndarray, layout: tuple[int, ...]) -> dict[str, list[float]]:
    parts, start = {}, 0
    # layout has 3 or 4 sizes; the fourth field (plugin_state) exists only for plugin models.
    for name, size in zip(_STATE_FIELDS, layout, strict=False):
        parts[name] = state[start : start + size].tolist()
        start += size
    return parts


def _join_state(physics_message: dict) -> np.ndarray:
    """The physics.get_state() vector that a /rollout/physics message holds."""
    parts = [physics_message[name] for name in _STATE_FIELDS if name in physics_message]
    return np.asarray([x for part in parts for x in part], dtype=np.float64)


def _camera_id(model: Any, camera: int | str) -> int:
    """A camera id from an id or a name; -1 is MuJoCo's free camera."""
    if isinstance(camera, str):
        names = [model.id2name(i, "camera") for i in range(model.ncam)]
        if camera not in names:
            raise UserError(f"no camera named {camera!r}; the model's cameras: {names}")
        return names.index(camera)
    if not -1 <= camera < model.ncam:
        raise UserError(f"camera id {camera} out of range: the model has {model.ncam} cameras")
    return int(camera)


def _camera_name(model: Any, camera_id: int) -> str:
    if camera_id == -1:
        return "free"
    return model.id2name(camera_id, "camera") or f"camera{camera_id}"


def _control_timestep(env: Any) -> float:
    try:
        return float(env.control_timestep())
    except (AttributeError, TypeError):
        return DEFAULT_STEP_SECONDS


def _version() -> str:
    from skilltransfer import __version__

    return __version__


def _git_revision() -> str | None:
    """HEAD of the checkout this package runs from, '-dirty' if tracked files changed."""
    from skilltransfer.provenance import provenance  # computed once per process

    git = provenance()["git"]
    if git is None:
        return None
    return git["revision"] + ("-dirty" if git["dirty"] else "")


def _run_metadata(run_metadata: dict, env: Any) -> dict[str, str]:
    """The `skilltransfer.run` record: every value JSON text (MCAP metadata holds strings)."""
    record: dict[str, Any] = {"task": None, "seed": None, "checkpoint": None, "config": None}
    record.update(run_metadata)
    record.setdefault("version", _version())
    record.setdefault("git_revision", _git_revision())
    record["format"] = FORMAT
    if env is not None:
        record["control_timestep"] = _control_timestep(env)
        try:
            spec = env.observation_spec()
            record["observation_spec"] = {k: list(v.shape) for k, v in spec.items()}
            record["action_shape"] = list(env.action_spec().shape)
        except (AttributeError, TypeError):
            pass  # an env without dict specs: the step messages still say it all
    return {key: json.dumps(value, default=str) for key, value in record.items()}


# ---------------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------------


@dataclass
class Episode:
    """One episode read back: step and physics messages as decoded JSON, in step order."""

    episode: int
    tag: str
    steps: list[dict]
    physics: list[dict]
    return_: float
    length: int
    complete: bool


@dataclass
class _FileContents:
    path: Path
    episodes: list[Episode]
    metadata: dict[str, Any]
    notes: list[str]
    topics: dict[str, int]
    first_log_time: int | None = None
    last_log_time: int | None = None
    finished: bool = False  # the footer was read: the file was closed properly


def _rollout_files(paths: str | Path | Iterable[str | Path]) -> list[Path]:
    """Files named by `paths`; a directory stands for the .mcap files in it, sorted."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    files = []
    for item in map(Path, paths):
        if item.is_dir():
            found = sorted(item.glob("*.mcap"))
            if not found:
                raise UserError(f"no .mcap files in directory {item}")
            files += found
        elif item.exists():
            files.append(item)
        else:
            raise UserError(f"no such file or directory: {item}")
    return files


def _read_file(path: Path) -> _FileContents:
    """Read every record that can be read; a cut-off or damaged tail ends the read with a note."""
    contents = _FileContents(path, [], {}, [], {})
    with open(path, "rb") as stream:
        head = stream.read(len(MCAP_MAGIC))
        if not MCAP_MAGIC.startswith(head):
            raise UserError(f"{path} is not an MCAP file (it does not start with the MCAP magic)")
        if len(head) < len(MCAP_MAGIC):
            contents.notes.append(
                f"{path.name}: file cut off before any record ({len(head)} bytes)"
            )
            return contents
        size = stream.seek(0, os.SEEK_END)
        stream.seek(0)
        topics: dict[int, str] = {}
        steps: dict[int, list[dict]] = {}
        physics: dict[int, list[dict]] = {}
        summaries: dict[int, dict] = {}
        damage: str | None = None
        try:
            # No record can be longer than the file: a length read from a cut-off tail must not
            # make the reader allocate gigabytes before it finds out.
            reader = StreamReader(stream, validate_crcs=True, record_size_limit=size)
            for record in reader.records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Metadata) and record.name == RUN_METADATA:
                    contents.metadata = _decode_metadata(record.metadata)
                elif isinstance(record, Message):
                    topic = topics.get(record.channel_id, f"channel {record.channel_id}")
                    contents.topics[topic] = contents.topics.get(topic, 0) + 1
                    if contents.first_log_time is None:
                        contents.first_log_time = record.log_time
                    contents.last_log_time = record.log_time
                    if topic == STEP_TOPIC:
                        message = _decode_json(record, topic, path)
                        steps.setdefault(message["episode"], []).append(message)
                    elif topic == PHYSICS_TOPIC:
                        message = _decode_json(record, topic, path)
                        physics.setdefault(message["episode"], []).append(message)
                    elif topic == EPISODE_TOPIC:
                        message = _decode_json(record, topic, path)
                        summaries[message["episode"]] = message
                elif isinstance(record, Footer):
                    contents.finished = True
        except InvalidMagic:
            # The opening magic was checked above: this is the closing one, after the footer.
            damage = "its closing magic is missing or wrong"
        except _DAMAGE as error:
            # A record that runs past the end of the file is a cut; anything else is damage
            # (bad bytes mid-file) and everything after it is lost too.
            if stream.tell() >= size or isinstance(error, RecordLengthLimitExceeded):
                damage = "cut off"
            else:
                damage = f"damaged near byte {stream.tell()} ({type(error).__name__})"

    for number, episode_steps in steps.items():
        summary = summaries.get(number)
        complete = summary is not None and len(episode_steps) == summary["length"] + 1
        rewards = sum(_float(s["reward"]) for s in episode_steps if not s["is_first"])
        contents.episodes.append(
            Episode(
                episode=number,
                tag=summary["tag"] if summary else episode_steps[0].get("tag", "eval"),
                steps=episode_steps,
                physics=physics.get(number, []),
                return_=_float(summary["return"]) if complete else rewards,
                length=int(summary["length"]) if complete else len(episode_steps) - 1,
                complete=complete,
            )
        )
        if not complete and damage is None:
            contents.notes.append(
                f"{path.name}: episode {number} has {len(episode_steps)} steps but no "
                "matching /rollout/episode record: incomplete"
            )
    complete_count = sum(e.complete for e in contents.episodes)
    if damage is not None:
        if complete_count:
            note = f"{path.name}: file {damage} after {complete_count} complete episodes; "
            note += "recovered them"
        else:
            note = f"{path.name}: file {damage} before any complete episode"
        partial = [e for e in contents.episodes if not e.complete]
        if partial:
            recovered = ", ".join(f"{len(e.steps)} steps of episode {e.episode}" for e in partial)
            note += f"; also {recovered} (incomplete)"
        contents.notes.append(note)
    elif not contents.finished:
        contents.notes.append(f"{path.name}: no footer: the writer did not finish this file")
    if not contents.metadata and contents.topics:
        contents.notes.append(f"{path.name}: no {RUN_METADATA} metadata record")
    if not steps and contents.topics:
        contents.notes.append(f"{path.name}: no {STEP_TOPIC} messages: not a rollout file")
    return contents


def _float(value: float | None) -> float:
    """A number read back; null is what the writer made of NaN (see _encode)."""
    return float("nan") if value is None else float(value)


def _decode_json(record: Message, topic: str, path: Path) -> dict:
    try:
        return json.loads(record.data)
    except ValueError as error:
        raise UserError(f"{path}: a {topic} message is not valid JSON ({error})") from error


def _decode_metadata(values: Mapping[str, str]) -> dict[str, Any]:
    decoded = {}
    for key, text in values.items():
        try:
            decoded[key] = json.loads(text)
        except ValueError:
            decoded[key] = text  # written by someone else: keep the raw string
    return decoded


def read_rollouts(path: str | Path) -> tuple[list[Episode], dict, list[str]]:
    """Episodes, run metadata and notes from a rollout file or a directory of them.

    A cut-off file yields every complete episode before the cut (and the steps of the
    incomplete one, marked `complete=False`), with a note saying so. For a directory the
    episodes of all its .mcap files come in file-name order and the metadata is the first
    file's.
    """
    episodes: list[Episode] = []
    metadata: dict = {}
    notes: list[str] = []
    for file in _rollout_files(path):
        contents = _read_file(file)
        episodes += contents.episodes
        metadata = metadata or contents.metadata
        notes += contents.notes
    return episodes, metadata, notes


def info(paths: str | Path | Iterable[str | Path]) -> list[dict]:
    """Per file: episodes, tags, returns and lengths (complete episodes), topics, duration."""
    summaries = []
    for file in _rollout_files(paths):
        contents = _read_file(file)
        complete = [e for e in contents.episodes if e.complete]
        first, last = contents.first_log_time, contents.last_log_time
        summaries.append(
            {
                "path": str(file),
                "episodes": [e.episode for e in complete],
                "tags": [e.tag for e in complete],
                "returns": [e.return_ for e in complete],
                "lengths": [e.length for e in complete],
                "incomplete_episodes": [e.episode for e in contents.episodes if not e.complete],
                "topics": dict(sorted(contents.topics.items())),
                "duration": 0.0 if first is None else (last - first) / 1e9,
                "finished": contents.finished,
                "task": contents.metadata.get("task"),
                "notes": contents.notes,
            }
        )
    return summaries


# ---------------------------------------------------------------------------------------------
# Exact replay
# ---------------------------------------------------------------------------------------------


def _env_for(metadata: dict, env_factory: Callable[[], Any] | None, path: Any) -> Any:
    if env_factory is not None:
        return env_factory()
    task = metadata.get("task")
    if not task:
        raise UserError(f"{path} names no task in its {RUN_METADATA} metadata; pass env_factory")
    from skilltransfer.envs import make_env

    return make_env(task, int(metadata.get("seed") or 0))


def _episodes_with_physics(path: Any, episode: int | None = None) -> tuple[list[Episode], dict]:
    episodes, metadata, _ = read_rollouts(path)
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
    return episodes, metadata


def _restore(physics: Any, message: dict) -> None:
    """Put the physics exactly in a logged state.

    Physics.step() runs mj_step2 first and assumes mj_step1's quantities are current, so after
    set_state the forward dynamics must be recomputed (forward()) before stepping or rendering.
    """
    state = _join_state(message)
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
    difference), steps (transitions compared), episodes, worst (episode, step), tolerance, ok,
    and notes.
    """
    episodes, metadata = _episodes_with_physics(path)
    env = _env_for(metadata, env_factory, path)
    physics = getattr(env, "physics", None)
    if physics is None:
        raise UserError("the environment has no .physics: verify needs a MuJoCo task")
    notes = [
        f"episode {e.episode} incomplete: checked its {len(e.steps)} recovered steps"
        for e in episodes
        if not e.complete
    ]
    max_deviation, compared, worst = 0.0, 0, None
    for episode in episodes:
        states = {message["step"]: message for message in episode.physics}
        # A fresh episode resets the env's step counter, so its time limit falls as it did.
        env.reset()
        for step in episode.steps:
            index, action = step["step"], step["action"]
            if not action or index not in states or index + 1 not in states:
                continue
            _restore(physics, states[index])
            timestep = env.step(np.asarray(action, dtype=np.float64))
            deviation = float(np.max(np.abs(physics.get_state() - _join_state(states[index + 1]))))
            if timestep.last():
                env.reset()  # else the next step() would reset instead of stepping
            compared += 1
            if worst is None or deviation > max_deviation:
                max_deviation, worst = deviation, {"episode": episode.episode, "step": index}
    if compared == 0:
        raise UserError(f"{path} has no step with both an action and the next state to compare")
    return {
        "max_deviation": max_deviation,
        "steps": compared,
        "episodes": len(episodes),
        "worst": worst,
        "tolerance": tolerance,
        "ok": max_deviation <= tolerance,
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
    if width % 2 or height % 2:
        raise UserError(f"video width and height must be even (H.264), got {width}x{height}")
    try:
        import imageio_ffmpeg
    except ImportError as error:
        raise UserError("writing mp4 needs imageio-ffmpeg: pip install imageio-ffmpeg") from error
    episodes, metadata = _episodes_with_physics(path, episode)
    env = _env_for(metadata, env_factory, path)
    physics = getattr(env, "physics", None)
    if physics is None:
        raise UserError("the environment has no .physics: replay needs a MuJoCo task")
    camera_id = _camera_id(physics.model, camera)
    fps = fps or 1.0 / _control_timestep(env)
    env.reset()

    out_mp4 = Path(out_mp4)
    out_mp4.parent.mkdir(parents=True, exist_ok=True)
    writer = imageio_ffmpeg.write_frames(
        str(out_mp4), (width, height), fps=fps, macro_block_size=2, ffmpeg_log_level="error"
    )
    writer.send(None)  # start ffmpeg
    total, done = sum(len(item.physics) for item in episodes), 0
    try:
        for item in episodes:
            for message in item.physics:
                _restore(physics, message)
                try:
                    frame = physics.render(height=height, width=width, camera_id=camera_id)
                except Exception as error:  # dm_control raises several types when GL is missing
                    raise UserError(
                        f"cannot render ({type(error).__name__}: {error}); set MUJOCO_GL=egl "
                        "or osmesa"
                    ) from error
                writer.send(np.ascontiguousarray(frame))
                done += 1
                if progress is not None:
                    progress(done, total)
    finally:
        writer.close()
    return out_mp4

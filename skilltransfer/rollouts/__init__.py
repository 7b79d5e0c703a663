"""Rollouts as MCAP files: write them during training, read them back, check and replay them.

The format is described in docs/rollouts.md. In short: JSON messages with JSON schemas (the
conventions Foxglove reads), zstd chunks, one file per episode by default
(`<prefix>_<tag>_<episode:06d>.mcap`), and a `skilltransfer.run` metadata record in every file.

- `RolloutLogger` (writer) buffers an episode in memory (cheap copies per step) and encodes and
  writes it at `end_episode`, so a process killed at any moment loses at most the episode in
  flight.
- `read_rollouts` (reader) reads a file or a directory of files and recovers every complete
  episode from a file that was cut off (a killed writer, a full disk, a partial copy).
- `info` summarizes files; `verify` (replay) restores each logged physics state, applies the
  logged action and compares with the next logged state; `replay_video` re-renders them.
"""

from skilltransfer.rollouts.format import (
    CAMERA_TOPIC_PREFIX,
    CHUNK_SIZE,
    EPISODE_SCHEMA,
    EPISODE_TOPIC,
    FORMAT,
    PHYSICS_SCHEMA,
    PHYSICS_TOPIC,
    RUN_METADATA,
    STEP_TOPIC,
)
from skilltransfer.rollouts.reader import MAX_CHUNK_BYTES, Episode, info, read_rollouts
from skilltransfer.rollouts.replay import replay_video, verify
from skilltransfer.rollouts.writer import RolloutLogger, encode_jpeg

__all__ = [
    "CAMERA_TOPIC_PREFIX",
    "CHUNK_SIZE",
    "EPISODE_SCHEMA",
    "EPISODE_TOPIC",
    "FORMAT",
    "MAX_CHUNK_BYTES",
    "PHYSICS_SCHEMA",
    "PHYSICS_TOPIC",
    "RUN_METADATA",
    "STEP_TOPIC",
    "Episode",
    "RolloutLogger",
    "encode_jpeg",
    "info",
    "read_rollouts",
    "replay_video",
    "verify",
]

"""The rollout file format: topics, JSON schemas, message encoding and the run metadata record.

docs/rollouts.md describes it for readers of the files. JSON messages with JSON schemas (the
conventions Foxglove reads), zstd chunks, and a `skilltransfer.run` metadata record in every
file. `check_message` is the reader's side of the schemas: what a message must hold before
anything uses it.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Any

import numpy as np

from skilltransfer.errors import UserError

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

# ---------------------------------------------------------------------------------------------
# Schemas
# ---------------------------------------------------------------------------------------------

_NUMBERS = {"type": "array", "items": {"type": "number"}}


def step_schema(observation_names: Iterable[str]) -> dict:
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


def encode(message: dict) -> bytes:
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


def physics_layout(physics: Any) -> tuple[int, ...] | None:
    """Sizes of qpos, qvel, act (and plugin_state) inside physics.get_state()."""
    if physics is None:
        return None
    model = physics.model
    layout: tuple[int, ...] = (model.nq, model.nv, model.na)
    if getattr(model, "nplugin", 0) > 0:
        layout += (physics.data.plugin_state.size,)
    return layout


STATE_FIELDS = ("qpos", "qvel", "act", "plugin_state")


def split_state(state: np.ndarray, layout: tuple[int, ...]) -> dict[str, list[float]]:
    parts, start = {}, 0
    # layout has 3 or 4 sizes; the fourth field (plugin_state) exists only for plugin models.
    for name, size in zip(STATE_FIELDS, layout, strict=False):
        parts[name] = state[start : start + size].tolist()
        start += size
    return parts


def join_state(physics_message: dict) -> np.ndarray:
    """The physics.get_state() vector that a /rollout/physics message holds."""
    parts = [physics_message[name] for name in STATE_FIELDS if name in physics_message]
    # null is what the writer made of NaN (see encode)
    return np.asarray([np.nan if x is None else x for part in parts for x in part], np.float64)


def camera_id(model: Any, camera: int | str) -> int:
    """A camera id from an id or a name; -1 is MuJoCo's free camera."""
    if isinstance(camera, str):
        names = [model.id2name(i, "camera") for i in range(model.ncam)]
        if camera not in names:
            raise UserError(f"no camera named {camera!r}; the model's cameras: {names}")
        return names.index(camera)
    if not -1 <= camera < model.ncam:
        raise UserError(f"camera id {camera} out of range: the model has {model.ncam} cameras")
    return int(camera)


def camera_name(model: Any, camera_id: int) -> str:
    if camera_id == -1:
        return "free"
    return model.id2name(camera_id, "camera") or f"camera{camera_id}"


def control_timestep(env: Any) -> float:
    try:
        return float(env.control_timestep())
    except (AttributeError, TypeError):
        return DEFAULT_STEP_SECONDS


def version() -> str:
    from skilltransfer.version import __version__

    return __version__


def _git_revision() -> str | None:
    """HEAD of the checkout this package runs from, '-dirty' if tracked files changed."""
    from skilltransfer.provenance import provenance  # computed once per process

    git = provenance()["git"]
    if git is None:
        return None
    return git["revision"] + ("-dirty" if git["dirty"] else "")


def run_record(run_metadata: dict, env: Any) -> dict[str, str]:
    """The `skilltransfer.run` record: every value JSON text (MCAP metadata holds strings)."""
    record: dict[str, Any] = {"task": None, "seed": None, "checkpoint": None, "config": None}
    record.update(run_metadata)
    record.setdefault("version", version())
    record.setdefault("git_revision", _git_revision())
    record["format"] = FORMAT
    if env is not None:
        record["control_timestep"] = control_timestep(env)
        try:
            spec = env.observation_spec()
            record["observation_spec"] = {k: list(v.shape) for k, v in spec.items()}
            record["action_shape"] = list(env.action_spec().shape)
        except (AttributeError, TypeError):
            pass  # an env without dict specs: the step messages still say it all
        model = model_fingerprint(getattr(env, "physics", None))
        if model is not None:
            record["model"] = model
    return {key: json.dumps(value, default=str) for key, value in record.items()}


def model_fingerprint(physics: Any) -> dict[str, Any] | None:
    """What identifies a MuJoCo model for replay: state sizes and joint names, in order.

    Two tasks can share a state size (cheetah and walker both have nq = nv = 9); their joint
    names differ, so replay can tell a file recorded with another model.
    """
    if physics is None:
        return None
    model = physics.model
    joints = [model.id2name(i, "joint") or f"joint{i}" for i in range(model.njnt)]
    return {"nq": int(model.nq), "nv": int(model.nv), "na": int(model.na), "joints": joints}


# ---------------------------------------------------------------------------------------------
# Checking messages read back
# ---------------------------------------------------------------------------------------------


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    # null is what the writer makes of NaN and infinity (see encode)
    return value is None or (isinstance(value, int | float) and not isinstance(value, bool))


def _is_numbers(value: Any) -> bool:
    return isinstance(value, list) and all(_is_number(x) for x in value)


def _is_observation(value: Any) -> bool:
    return isinstance(value, dict) and all(_is_numbers(v) for v in value.values())


_CHECKS = {
    STEP_TOPIC: {
        "episode": _is_int,
        "tag": lambda v: isinstance(v, str),
        "step": lambda v: _is_int(v) and v >= 0,
        "is_first": lambda v: isinstance(v, bool),
        "is_last": lambda v: isinstance(v, bool),
        "is_terminal": lambda v: isinstance(v, bool),
        "observation": _is_observation,
        "action": _is_numbers,
        "reward": _is_number,
        "discount": _is_number,
    },
    EPISODE_TOPIC: {
        "episode": _is_int,
        "tag": lambda v: isinstance(v, str),
        "return": _is_number,
        "length": lambda v: _is_int(v) and v >= 0,
        "terminal": lambda v: isinstance(v, bool),
    },
    PHYSICS_TOPIC: {
        "episode": _is_int,
        "step": lambda v: _is_int(v) and v >= 0,
        "time": lambda v: _is_number(v) and v is not None,
        "qpos": _is_numbers,
        "qvel": _is_numbers,
        "act": _is_numbers,
    },
}


def check_message(topic: str, message: Any) -> str | None:
    """What is wrong with a decoded message of one of the schemas above; None if nothing."""
    if not isinstance(message, dict):
        return "not a JSON object"
    for key, valid in _CHECKS[topic].items():
        if key not in message:
            return f"no '{key}'"
        if not valid(message[key]):
            return f"'{key}' has the wrong type"
    if topic == PHYSICS_TOPIC and not _is_numbers(message.get("plugin_state", [])):
        return "'plugin_state' has the wrong type"
    return None

"""The checkpoint folder format: what a save writes and how a load checks it, file by file.

A checkpoint is one folder with `weights.safetensors` (every tensor) and `metadata.json`
(everything else, with the sha256 and size of the weights). Every file read here is treated as
hostile (skilltransfer.safefile reads it): it must be a regular file (never a link, FIFO or
device), no larger than a limit and exactly the size its metadata records, before a byte of it
is hashed or parsed.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from skilltransfer.errors import UserError
from skilltransfer.safefile import (
    UnsafeFile,
    check_json_tree,
    decode_text,
    hash_regular,
    read_regular,
    sha256,
)

if TYPE_CHECKING:  # torch is imported lazily so that listing checkpoints stays fast
    import torch

#: Metadata key of a periodic save its run kept as a milestone (`train.keep_interval`).
KEPT = "kept"


def is_final(metadata: Mapping[str, Any]) -> bool:
    """Never rewritten: a finished run's checkpoint, or a save its run kept as a milestone."""
    return metadata.get("complete") is True or metadata.get(KEPT) is True


WEIGHTS_FILE = "weights.safetensors"
METADATA_FILE = "metadata.json"
# Far above any SQL network (a few MB) and far below what would exhaust a machine's memory.
MAX_WEIGHTS_BYTES = 4 << 30
MAX_METADATA_BYTES = 64 << 20


# ------------------------------------------------------------------------------ reading


# Fields the registry and its listings read, with the JSON types they must have when present.
_FIELD_TYPES: dict[str, tuple[type, ...]] = {
    "name": (str,),
    "version": (int,),
    "task": (str,),
    "parent": (str, type(None)),
    "created": (str,),
    "eval_returns": (list,),
}


def parse_metadata(data: bytes) -> dict[str, Any]:
    """metadata.json's bytes as a dict; UnsafeFile saying why if they are not UTF-8 JSON, not
    an object, or give a field the registry reads the wrong type."""
    text = decode_text(data, METADATA_FILE)
    try:
        metadata = json.loads(text)
    except (ValueError, RecursionError):  # RecursionError: absurdly deep nesting
        raise UnsafeFile(f"{METADATA_FILE} is not valid JSON") from None
    if not isinstance(metadata, dict):
        raise UnsafeFile(f"{METADATA_FILE} is not a JSON object")
    check_json_tree(metadata, METADATA_FILE)
    for key, types in _FIELD_TYPES.items():
        value = metadata.get(key)
        if key in metadata and (not isinstance(value, types) or isinstance(value, bool)):
            expected = " or ".join(_json_kind_of(t) for t in types)
            raise UnsafeFile(f"{METADATA_FILE}: {key!r} is {_json_kind(value)}, not {expected}")
    evals = metadata.get("eval_returns", [])
    if not all(isinstance(row, dict) for row in evals):
        raise UnsafeFile(f"{METADATA_FILE}: 'eval_returns' holds something other than objects")
    return metadata


_KIND_NAMES = {dict: "an object", list: "a list", str: "a string", bool: "a boolean"}


def _json_kind_of(kind: type) -> str:
    return "null" if kind is type(None) else _KIND_NAMES.get(kind, "an integer")


def _json_kind(value: Any) -> str:
    return "null" if value is None else _KIND_NAMES.get(type(value), "a number")


def read_metadata(folder: Path) -> tuple[bytes, dict[str, Any]]:
    """The raw bytes and the parsed content of a folder's metadata.json."""
    data = read_regular(folder / METADATA_FILE, MAX_METADATA_BYTES)
    return data, parse_metadata(data)


def metadata_sha256(folder: Path) -> str | None:
    """The sha256 of a folder's metadata.json; None if it is absent or unsafe."""
    try:
        return sha256(read_regular(folder / METADATA_FILE, MAX_METADATA_BYTES))
    except UnsafeFile:
        return None


# ------------------------------------------------------------------------------ checking


def check_folder(
    folder: Path, expected_metadata_sha256: str | None, keep_weights: bool
) -> tuple[list[str], bytes | None]:
    """Re-hash a checkpoint folder; (problems, the weights' bytes if kept and all is well).

    `expected_metadata_sha256` is the index's value for a registry checkpoint, None for a
    folder named by path (then only its own metadata.json vouches for the weights).
    """
    if not folder.is_dir():
        return [f"folder {folder} is missing"], None
    try:
        metadata_bytes = read_regular(folder / METADATA_FILE, MAX_METADATA_BYTES)
        # The hash first, so that an edited file reads as edited rather than as bad JSON.
        if expected_metadata_sha256 and sha256(metadata_bytes) != expected_metadata_sha256:
            return [f"{METADATA_FILE}: sha256 differs from the index (changed after saving)"], None
        metadata = parse_metadata(metadata_bytes)
    except UnsafeFile as problem:
        return [str(problem)], None
    files = metadata.get("files")
    if not isinstance(files, dict) or WEIGHTS_FILE not in files:
        return [f"{METADATA_FILE} records no sha256 for {WEIGHTS_FILE}"], None
    sizes = metadata.get("file_bytes")
    sizes = sizes if isinstance(sizes, dict) else {}
    problems: list[str] = []
    weights = None
    for filename, expected in files.items():
        if not isinstance(filename, str) or Path(filename).name != filename or not filename:
            problems.append(f"{METADATA_FILE} lists an unsafe file name {filename!r}")
            continue
        size = sizes.get(filename)
        size = size if isinstance(size, int) and not isinstance(size, bool) else None
        path = folder / filename
        try:
            if keep_weights and filename == WEIGHTS_FILE:
                data = read_regular(path, MAX_WEIGHTS_BYTES, size)
                digest = sha256(data)
            else:
                digest = hash_regular(path, MAX_WEIGHTS_BYTES, size)
                data = None
        except UnsafeFile as problem:
            problems.append(str(problem))
            continue
        if digest != expected:
            problems.append(f"{filename}: sha256 mismatch (corrupt or modified)")
        elif data is not None:
            weights = data
    return problems, None if problems else weights


def non_finite_tensor(tensors: Mapping[str, torch.Tensor]) -> str | None:
    """The name of the first floating-point tensor holding a NaN or an infinity, if any."""
    import torch

    for key, tensor in tensors.items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            return key
    return None


# ------------------------------------------------------------------------------ writing


def serialize(tensors: Mapping[str, torch.Tensor]) -> bytes:
    """The safetensors bytes of a flat name -> tensor dict, moved to the CPU."""
    import torch
    from safetensors.torch import save as save_safetensors

    if not isinstance(tensors, Mapping):
        raise TypeError(f"tensors must be a mapping of str to tensor, not {type(tensors).__name__}")
    clean: dict[str, torch.Tensor] = {}
    storages: set[int] = set()
    for key, tensor in tensors.items():
        if not isinstance(key, str) or not key:
            raise TypeError(f"tensor keys must be non-empty strings, not {key!r}")
        if not isinstance(tensor, torch.Tensor):
            raise TypeError(
                f"tensors[{key!r}] is a {type(tensor).__name__}, not a torch.Tensor; "
                "non-tensor state belongs in the metadata"
            )
        tensor = tensor.detach().to("cpu").contiguous()
        # safetensors refuses tensors that share memory (tied or aliased): store a copy.
        storage = tensor.untyped_storage().data_ptr()
        if storage in storages:
            tensor = tensor.clone()
        storages.add(tensor.untyped_storage().data_ptr())
        clean[key] = tensor
    bad = non_finite_tensor(clean)
    if bad is not None:  # a load would refuse it: never replace a good save with it
        raise UserError(f"not saved: tensor {bad!r} holds non-finite weights (NaN or infinity)")
    return save_safetensors(clean)


def stamp(
    base: Mapping[str, Any], name: str, version: int, *, created: str, updated: str, path: Path
) -> dict[str, Any]:
    """The caller's metadata with the registry's identity fields, which come first in the file."""
    identity = {"name": name, "version": version, "created": created, "updated": updated}
    identity["path"] = str(path)
    return {**identity, **{key: value for key, value in base.items() if key not in identity}}


def dump_json(metadata: Mapping[str, Any]) -> str:
    try:
        return json.dumps(metadata, indent=2, ensure_ascii=False, default=_json_default) + "\n"
    except (TypeError, ValueError) as error:
        raise TypeError(f"checkpoint metadata is not JSON-serialisable: {error}") from None


def _json_default(value: Any) -> Any:
    """Convert the non-JSON values training code naturally has at hand (paths, numpy, configs)."""
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, Mapping):  # e.g. an OmegaConf DictConfig
        return dict(value)
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    if isinstance(value, Sequence) and not isinstance(value, (str, bytes)):
        return list(value)
    if hasattr(value, "tolist"):  # numpy / torch scalars and small arrays
        numel = value.numel() if callable(getattr(value, "numel", None)) else value.size
        if numel <= 64:
            return value.tolist()
        raise TypeError(f"an array of {numel} elements belongs in the tensors, not the metadata")
    raise TypeError(f"a {type(value).__name__} cannot be stored as JSON")

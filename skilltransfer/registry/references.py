"""Names, references and where the registry is: the vocabulary every other part uses."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from skilltransfer.errors import UserError

ENV_VAR = "SKILLTRANSFER_REGISTRY"
DEFAULT_DIRNAME = "checkpoints"
REF_SYNTAX = "NAME, NAME@vN, NAME@latest or a checkpoint folder path"

MAX_VERSION = 2**63 - 1
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")
_TAG_RE = re.compile(r"v[1-9][0-9]*|latest")


def registry_root(explicit: str | os.PathLike[str] | None = None) -> Path:
    """The registry folder: `explicit`, else $SKILLTRANSFER_REGISTRY, else ./checkpoints."""
    if explicit is not None and os.fspath(explicit) != "":
        raw: str | os.PathLike[str] = explicit
    elif os.environ.get(ENV_VAR):
        raw = os.environ[ENV_VAR]
    else:
        raw = Path.cwd() / DEFAULT_DIRNAME
    root = Path(raw).expanduser().absolute()
    if root.exists() and not root.is_dir():
        raise UserError(f"registry root {root} is not a folder")
    return root


@dataclass(frozen=True)
class Checkpoint:
    """One saved version of a skill.

    `metadata` is the content of metadata.json, except that `path` is where the folder is now
    (the registry may have been moved or copied since the save).
    """

    name: str
    version: int
    path: Path
    metadata: dict[str, Any]

    @property
    def ref(self) -> str:
        """The reference that names exactly this checkpoint: 'NAME@vN'."""
        return f"{self.name}@v{self.version}"

    def __str__(self) -> str:
        return self.ref


def parents_of(metadata: dict[str, Any]) -> list[str]:
    """The references a checkpoint descends from: `parents` where it lists several (a
    composite of `skilltransfer compose`), else its one `parent`, else none.

    `parent` stays the first of `parents`, so readers that know one parent still see one."""
    parents = metadata.get("parents")
    if isinstance(parents, list) and parents and all(isinstance(p, str) for p in parents):
        return list(parents)
    parent = metadata.get("parent")
    return [str(parent)] if parent else []


def parse_ref(ref: str) -> tuple[str, int | None] | Path:
    """NAME / NAME@vN / NAME@latest -> (name, version or None for latest); a path -> Path."""
    if not isinstance(ref, str) or not ref.strip():
        raise UserError(f"empty checkpoint reference; expected {REF_SYNTAX}")
    separators = {os.sep, "/"} | ({os.altsep} if os.altsep else set())
    if any(sep in ref for sep in separators) or ref.startswith((".", "~")):
        return Path(ref).expanduser()
    name, at, tag = ref.partition("@")
    if not NAME_RE.fullmatch(name) or (at and not _TAG_RE.fullmatch(tag)):
        raise UserError(f"malformed checkpoint reference '{ref}'; expected {REF_SYNTAX}")
    if not at or tag == "latest":
        return name, None
    version = int(tag[1:])
    if version > MAX_VERSION:  # the index stores versions as SQLite (64-bit) integers
        raise UserError(f"version in '{ref}' is too large; versions are at most {MAX_VERSION}")
    return name, version


def check_name(name: object) -> str:
    """`name` if it is a valid checkpoint name, else a UserError saying what is valid."""
    if not isinstance(name, str) or not NAME_RE.fullmatch(name):
        raise UserError(
            f"invalid checkpoint name {name!r}; use up to 100 letters, digits, '_', '-' or '.', "
            "starting with a letter or digit"
        )
    return name

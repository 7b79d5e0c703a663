"""The registry's writes: add a version, replace one, remove one, adopt folders it lacks.

Each runs in one index write transaction (`Index.write`): the folder is renamed into (or out
of) place and the index row changed while the lock is held, and a transaction that does not
commit has its renames undone before the lock is released. Nothing here moves a folder that an
index row names anywhere but back into place.
"""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from skilltransfer.errors import UserError
from skilltransfer.registry.folder import METADATA_FILE, dump_json, is_final, stamp
from skilltransfer.registry.housekeeping import (
    Internal,
    delete,
    disk_versions,
    require_real_dir_or_absent,
    version_folder,
)
from skilltransfer.registry.index import Index, Row
from skilltransfer.registry.ownership import other_owner
from skilltransfer.safefile import fsync_dir, sha256, write_new_file

#: Tests set this to stop a save at a named point and kill the process there, to check that a
#: crash never leaves a half checkpoint visible. It is called as hook(point, folder) at:
#: "staged" (files written to the temporary folder, nothing locked or committed), "renamed"
#: (new version's folder in place, lock held, index not committed) and "swapping" (a replace
#: with the old folder moved aside and the new one not yet in place). None in normal use.
_fault_hook: Callable[[str, Path], None] | None = None


def commit_new(
    index: Index, internal: Internal, name: str, staging: Path, base: dict[str, Any]
) -> tuple[int, dict[str, Any]]:
    """Publish a staged folder (weights written) as the next version; (version, metadata)."""
    _fault("staged", staging)
    root = internal.root
    with index.connect(create=True) as conn, index.write(_open(conn)) as tx:
        assert conn is not None
        _recover(index, internal, conn, name)
        # Above everything known: a lost index must not hand out a number again.
        known = [v for v, _ in internal.previous_copies(name)] + disk_versions(root, name)
        version = max([index.last_version(conn, name), *known]) + 1
        now = _now()
        final = version_folder(root, name, version)
        text = dump_json(stamp(base, name, version, created=now, updated=now, path=final))
        write_new_file(staging / METADATA_FILE, text.encode())
        fsync_dir(staging)
        require_real_dir_or_absent(final.parent)
        final.parent.mkdir(exist_ok=True)
        tx.rename(staging, final)
        fsync_dir(final.parent)
        _fault("renamed", final)
        tx.execute(
            "INSERT INTO names (name, last_version) VALUES (?, ?) "
            "ON CONFLICT (name) DO UPDATE SET last_version = excluded.last_version",
            (name, version),
        )
        tx.execute(
            "INSERT INTO checkpoints (name, version, revision, metadata, metadata_sha256)"
            " VALUES (?, ?, 1, ?, ?)",
            (name, version, text, sha256(text.encode())),
        )
    return version, json.loads(text)  # as stored


def commit_replace(
    index: Index, internal: Internal, name: str, version: int, staging: Path, base: dict[str, Any]
) -> dict[str, Any]:
    """Swap a staged folder in for an existing, unfinished version; its new metadata.

    The old folder goes to previous/ under the lock; readers that catch the swap read it
    there, as the index vouches for it until the commit.
    """
    final = version_folder(internal.root, name, version)
    owner = other_owner(internal, name, version)
    if owner is not None:
        raise UserError(
            f"{name}@v{version} is being written by another run ({owner}); not replaced"
        )
    with index.connect(create=True) as conn:
        assert conn is not None
        old = _replaceable(index, conn, name, version)
        created = old.metadata().get("created", _now())
        text = dump_json(stamp(base, name, version, created=created, updated=_now(), path=final))
        write_new_file(staging / METADATA_FILE, text.encode())
        fsync_dir(staging)
        _fault("staged", staging)

        previous = internal.area("previous") / internal.previous_name(name, version)
        with index.write(conn) as tx:
            _recover(index, internal, conn, name)
            _replaceable(index, conn, name, version)  # still there, still unfinished
            require_real_dir_or_absent(final.parent)
            if os.path.lexists(final):
                tx.rename(final, previous)
            _fault("swapping", final)
            tx.rename(staging, final)
            fsync_dir(final.parent)
            tx.execute(
                "UPDATE checkpoints SET revision = revision + 1, metadata = ?, "
                "metadata_sha256 = ? WHERE name = ? AND version = ?",
                (text, sha256(text.encode()), name, version),
            )
    # Committed: the old copy is garbage. Its folder name is ours alone, so deleting it
    # outside the lock cannot touch another writer's files.
    delete(previous)
    return json.loads(text)  # as stored


def remove_version(index: Index, internal: Internal, name: str, version: int) -> None:
    """Delete a version's index row and move its folder to the trash, then empty that."""
    final = version_folder(internal.root, name, version)
    trash = None
    with index.connect(create=True) as conn, index.write(_open(conn)) as tx:
        assert conn is not None
        if index.fetch(conn, name, version) is None:
            raise index.not_found(conn, name, version, action="remove")
        tx.execute("DELETE FROM checkpoints WHERE name = ? AND version = ?", (name, version))
        require_real_dir_or_absent(final.parent)
        if os.path.lexists(final):
            trash = internal.area("trash") / os.urandom(16).hex()
            tx.rename(final, trash)
        # Tidy NAME/ once its last version is gone; under the lock, because a writer creates
        # NAME/ just before renaming its new version into it.
        with contextlib.suppress(OSError):
            final.parent.rmdir()
    if trash is not None:
        delete(trash)


def adopt_folders(
    index: Index, internal: Internal, rows_for: Callable[[set[tuple[str, int]]], list[Row]]
) -> list[Row]:
    """Index folders already in place that the index lacks (a checkout's shipped skills).

    `rows_for(known)` picks them, given the (name, version) pairs indexed, under the write
    lock: a save between its rename and its commit holds that lock, so its folder is either
    committed (known) or renamed back out of place (gone) by the time it is looked at.
    """
    with index.connect(create=True) as conn, index.write(_open(conn)) as tx:
        assert conn is not None
        rows = rows_for({(row.name, row.version) for row in index.fetch_all(conn)})
        for row in rows:
            tx.execute(
                "INSERT INTO checkpoints (name, version, revision, metadata, metadata_sha256)"
                " VALUES (?, ?, 1, ?, ?)",
                (row.name, row.version, row.metadata_text, row.metadata_sha256),
            )
            tx.execute(
                "INSERT INTO names (name, last_version) VALUES (?, ?) ON CONFLICT (name) "
                "DO UPDATE SET last_version = max(last_version, excluded.last_version)",
                (row.name, row.version),
            )
    return rows


class VersionGone(UserError):
    """The version a save would replace is no longer in the index (removed meanwhile)."""


def _replaceable(index: Index, conn: sqlite3.Connection, name: str, version: int) -> Row:
    row = index.fetch(conn, name, version)
    if row is None:
        raise VersionGone(f"{name}@v{version} was removed from the registry")
    if is_final(row.metadata()):
        raise UserError(
            f"{name}@v{version} is a finished or kept checkpoint and is never rewritten; "
            "save a new version instead"
        )
    return row


def _recover(index: Index, internal: Internal, conn: sqlite3.Connection, name: str) -> None:
    rows = {row.version: row for row in index.fetch_all(conn, name)}
    internal.recover(name, rows)


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _fault(point: str, path: Path) -> None:
    if _fault_hook is not None:
        _fault_hook(point, path)


def _open(conn: sqlite3.Connection | None) -> sqlite3.Connection:
    """`connect(create=True)` always yields a connection; this says so to the type checker."""
    assert conn is not None
    return conn

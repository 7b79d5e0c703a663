"""The registry's own folders under ROOT/.registry/, and the cleaning up after dead saves.

    staging/    NAME@PID@HOST@HEX32      a save being written (deleted once its writer is dead)
    previous/   NAME@vN.HEX12            the old copy of a version while a save replaces it
    orphans/    LABEL.HEX12              kept for inspection, never deleted by the registry
    trash/      HEX32 or LABEL.HEX12     being deleted

Two rules keep cleaning from reaching anything else: these folders are checked with lstat
and never used if they are symbolic links, and only entries whose names match the patterns
above are ever deleted; anything else found there is left alone.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import socket
import stat
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

from skilltransfer.errors import UserError
from skilltransfer.registry.folder import (
    METADATA_FILE,
    check_folder,
    is_final,
    metadata_sha256,
    read_metadata,
)
from skilltransfer.registry.index import Row
from skilltransfer.registry.references import NAME_RE
from skilltransfer.safefile import UnsafeFile, decode_text, is_real_dir, sha256

INTERNAL_DIRNAME = ".registry"
# A staging folder this old is abandoned even if its writer's pid looks alive (pids get reused).
STALE_STAGING_S = 6 * 3600.0

HOST = re.sub(r"[^A-Za-z0-9.-]", "-", socket.gethostname()) or "host"
_STAGING_RE = re.compile(rf"({NAME_RE.pattern})@([0-9]+)@([A-Za-z0-9.-]+)@[0-9a-f]{{32}}")
_TRASH_RE = re.compile(r"[0-9a-f]{32}|(replaced|previous)\.[0-9a-f]{12}")
_VERSION_DIR_RE = re.compile(r"v([1-9][0-9]*)")


class Internal:
    """ROOT/.registry and its areas, refusing any that is a symbolic link."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.dir = root / INTERNAL_DIRNAME

    def area(self, name: str) -> Path:
        """The area's folder, created if needed; a UserError if it (or .registry) is a link."""
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            pass  # a file: refused below, as .registry cannot be made in it
        except PermissionError as error:
            raise UserError(f"cannot write to the registry at {self.root}: {error}") from None
        for folder in (self.dir, self.dir / name):
            try:
                folder.mkdir(exist_ok=True)
            except FileExistsError:
                pass  # a file or a dangling link: refused just below
            except PermissionError as error:
                raise UserError(f"cannot write to the registry at {self.root}: {error}") from None
            _require_real_dir(folder)
        return self.dir / name

    def existing_area(self, name: str) -> Path | None:
        """The area's folder if it exists as a real folder (readers never follow a link)."""
        folder = self.dir / name
        return folder if is_real_dir(self.dir) and is_real_dir(folder) else None

    # ---------------------------------------------------------------------------- staging

    def new_staging_folder(self, name: str) -> Path:
        """NAME@PID@HOST@RANDOM: lets a later save tell whether the writer is still alive."""
        folder = self.area("staging") / f"{name}@{os.getpid()}@{HOST}@{uuid.uuid4().hex}"
        folder.mkdir()
        return folder

    def clean_stale(self) -> None:
        """Delete staging folders of saves that died, and the trash. Matching names only."""
        staging = self.existing_area("staging")
        for folder in staging.iterdir() if staging is not None else ():
            match = _STAGING_RE.fullmatch(folder.name)
            if match is None:
                continue  # not a name this module makes: not ours to delete
            try:
                age = time.time() - os.lstat(folder).st_mtime
            except OSError:
                continue  # its writer just committed or removed it
            dead = match.group(3) == HOST and not _pid_alive(int(match.group(2)))
            if dead or age > STALE_STAGING_S:
                delete(folder)
        # Trash is only ever things already decided to be deleted; racing another deleter is
        # harmless.
        trash = self.existing_area("trash")
        for entry in trash.iterdir() if trash is not None else ():
            if _TRASH_RE.fullmatch(entry.name):
                delete(entry)

    # --------------------------------------------------------------------------- previous

    def previous_name(self, name: str, version: int) -> str:
        return f"{name}@v{version}.{uuid.uuid4().hex[:12]}"

    def previous_copies(self, name: str, version: int | None = None) -> list[tuple[int, Path]]:
        """(version, folder) of the previous copies of `name` (of one version, if given)."""
        previous = self.existing_area("previous")
        if previous is None:
            return []
        pattern = re.compile(re.escape(name) + r"@v([1-9][0-9]*)\.[0-9a-f]{12}")
        found = []
        for entry in sorted(previous.iterdir()):
            match = pattern.fullmatch(entry.name)
            if match and (version is None or int(match.group(1)) == version):
                found.append((int(match.group(1)), entry))
        return found

    def recover(self, name: str, rows: dict[int, Row]) -> None:
        """Repair what a crashed replace of `name` left behind. Call holding the write lock.

        The index is the truth: of a version's folder and its previous copies, the one whose
        metadata.json hashes to the index's value belongs in place; the others are garbage.
        A copy may vanish meanwhile: its writer, having committed, deletes it without the lock.
        """
        for version, candidate in self.previous_copies(name):
            row = rows.get(version)
            with contextlib.suppress(FileNotFoundError):
                if row is not None:
                    final = version_folder(self.root, name, version)
                    if metadata_sha256(final) != row.metadata_sha256 and (
                        metadata_sha256(candidate) == row.metadata_sha256
                    ):
                        if os.path.lexists(final):  # the uncommitted copy of a crashed replace
                            self.move_aside(final, "trash", "replaced")
                        final.parent.mkdir(parents=True, exist_ok=True)
                        os.rename(candidate, final)
                        continue
                self.move_aside(candidate, "trash", "previous")

    def move_aside(self, path: Path, area: str, label: str) -> Path:
        target = self.area(area) / f"{label}.{uuid.uuid4().hex[:12]}"
        os.rename(path, target)
        return target


# ------------------------------------------------------------------------ the checkpoint folders


def version_folder(root: Path, name: str, version: int) -> Path:
    """Where version `version` of `name` lives: ROOT/NAME/vN."""
    return root / name / f"v{version}"


def disk_versions(root: Path, name: str) -> list[int]:
    """The versions of `name` that have a folder on disk, indexed or not."""
    folder = root / name
    if not is_real_dir(folder):
        return []
    return sorted(
        int(match.group(1))
        for entry in folder.iterdir()
        if (match := _VERSION_DIR_RE.fullmatch(entry.name))
    )


def checkpoint_folders(root: Path) -> Iterator[tuple[str, int, Path]]:
    """(name, version, folder) of every NAME/vN/ with a metadata.json; links are skipped.

    The root itself may be a link (a registry kept on another disk): that is the user's choice.
    """
    if not root.is_dir():
        return
    for top in sorted(root.iterdir()):
        if not NAME_RE.fullmatch(top.name) or not is_real_dir(top):
            continue
        for entry in sorted(top.iterdir()):
            match = _VERSION_DIR_RE.fullmatch(entry.name)
            if match and is_real_dir(entry) and os.path.lexists(entry / METADATA_FILE):
                yield top.name, int(match.group(1)), entry


def folder_row(name: str, version: int, folder: Path) -> Row:
    """The index row a version folder stands for; UnsafeFile saying why it cannot be one."""
    data, metadata = read_metadata(folder)
    if metadata.get("name") != name or metadata.get("version") != version:
        raise UnsafeFile(
            f"its {METADATA_FILE} names {metadata.get('name')!r} "
            f"version {metadata.get('version')!r}"
        )
    return Row(name, version, 1, decode_text(data, METADATA_FILE), sha256(data))


def adoptable_row(name: str, version: int, folder: Path) -> Row:
    """The row of a folder the registry may index by itself, without `reindex`: finished (or a
    kept milestone) and verified against the digests in its own metadata.json. UnsafeFile
    saying why not.

    An unfinished folder may be what a killed save left; only `reindex`, asked for, takes it.
    """
    row = folder_row(name, version, folder)
    if not is_final(row.metadata()):
        raise UnsafeFile(
            f"its {METADATA_FILE} marks it neither complete nor kept (an unfinished save)"
        )
    problems, _ = check_folder(folder, row.metadata_sha256, keep_weights=False)
    if problems:
        raise UnsafeFile("it fails verification: " + "; ".join(problems))
    return row


def rows_from_folders(internal: Internal) -> tuple[list[Row], list[str], dict[str, int]]:
    """What `reindex` rebuilds the index from: (rows, folders skipped and why, highest version
    of each name seen on disk, previous copies included)."""
    rows: list[Row] = []
    skipped: list[str] = []
    seen: dict[str, int] = {}
    for name, version, folder in checkpoint_folders(internal.root):
        seen[name] = max(seen.get(name, 0), version)
        try:
            rows.append(folder_row(name, version, folder))
        except UnsafeFile as problem:
            skipped.append(f"{folder}: {problem}")
    previous = internal.existing_area("previous")
    pattern = re.compile(rf"({NAME_RE.pattern})@v([1-9][0-9]*)\.[0-9a-f]{{12}}")
    for entry in previous.iterdir() if previous is not None else ():
        if match := pattern.fullmatch(entry.name):
            name, version = match.group(1), int(match.group(2))
            seen[name] = max(seen.get(name, 0), version)
    return rows, skipped, seen


def require_real_dir_or_absent(path: Path) -> None:
    """A UserError if `path` exists as anything but a real folder (say, a link)."""
    if os.path.lexists(path):
        _require_real_dir(path)


def _require_real_dir(path: Path) -> None:
    mode = os.lstat(path).st_mode
    if stat.S_ISLNK(mode):
        raise UserError(
            f"{path} is a symbolic link; the registry never follows links in its own folders "
            "(remove the link, and look at what it points to)"
        )
    if not stat.S_ISDIR(mode):
        raise UserError(f"{path} is not a folder; the registry needs it to be one (move it away)")


def delete(path: Path) -> None:
    """Delete a file, link or folder without following any link (a link itself is unlinked)."""
    with contextlib.suppress(OSError):
        if is_real_dir(path):
            shutil.rmtree(path, ignore_errors=True)  # rmtree never follows links inside
        else:
            os.unlink(path)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # exists but is not ours, or cannot tell: assume alive
    return True

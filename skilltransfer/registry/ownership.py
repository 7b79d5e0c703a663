"""Which process owns a version it is writing: one lock file per version, held with flock.

A training run owns the version it continues or created, from before its first step (a
resume) or its first save (a new version) to its end, so that a second run cannot take turns
replacing it. The lock is the kernel's (flock on .registry/locks/NAME@vN.lock), so it is
released when its process exits, however it exits: a lock file left by a dead process is
stale by construction, and the next claim simply takes it. The file records the owner's pid
and host, for the message that names it. Lock files are never deleted: unlinking a flock
file lets two processes lock two different files of one name.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path

from skilltransfer.errors import UserError
from skilltransfer.registry.housekeeping import HOST, Internal

_HELD: dict[Path, int] = {}  # this process's claims: lock path -> open descriptor


def _lock_path(internal: Internal, name: str, version: int) -> Path:
    return internal.area("locks") / f"{name}@v{version}.lock"


def claim(internal: Internal, name: str, version: int) -> None:
    """Own NAME@vN for the rest of this process (or until `release`); UserError naming the
    owner if another live process owns it."""
    path = _lock_path(internal, name, version)
    if path in _HELD:
        return
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        owner = _owner(fd)
        os.close(fd)
        raise UserError(
            f"{name}@v{version} is being written by another run ({owner}); wait for it to end "
            "or stop it, or start from a copy with finetune --from"
        ) from None
    os.ftruncate(fd, 0)
    os.write(fd, f"pid {os.getpid()} on {HOST}\n".encode())
    _HELD[path] = fd


def release(internal: Internal, name: str, version: int) -> None:
    """Give up this process's claim on NAME@vN, if it holds one."""
    fd = _HELD.pop(internal.dir / "locks" / f"{name}@v{version}.lock", None)
    if fd is not None:
        os.close(fd)  # closing the descriptor releases the flock


def other_owner(internal: Internal, name: str, version: int) -> str | None:
    """Who owns NAME@vN if another live process does ('pid P on HOST'); else None."""
    path = internal.dir / "locks" / f"{name}@v{version}.lock"
    if path in _HELD:
        return None
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | os.O_NOFOLLOW)
    except OSError:
        return None  # no lock file (never claimed) or none readable: nobody to name
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _owner(fd)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _owner(fd: int) -> str:
    with contextlib.suppress(OSError):
        text = os.pread(fd, 200, 0).decode("utf-8", "replace").strip()
        if text:
            return text
    return "a process that is starting"

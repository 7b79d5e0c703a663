"""Where a result came from: package versions, Python, platform and the source revision.

Checkpoints and run folders record `provenance()` so that a skill kept for months can be traced
back to the code that produced it. Nothing here may fail: a missing package or a source tree
outside git is recorded as None, never raised.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import importlib.metadata
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

# Distributions whose versions change results; names as pip knows them.
PACKAGES = ("skilltransfer", "torch", "numpy", "mujoco", "dm-control", "hydra-core", "mcap")

_GIT_TIMEOUT_S = 5.0


def provenance() -> dict[str, Any]:
    """Describe the running code: `packages`, `python`, `platform` and `git`.

    `git` is `{"revision": SHA, "dirty": bool, "diff_sha256": HEX}` when the skilltransfer
    package is imported from a git checkout (dirty: tracked files differ from that revision;
    diff_sha256: SHA-256 of `git diff HEAD`, so two runs of one modified tree can be told from
    runs of differently modified ones), else None. The result is
    computed once per process, because the code that is running was fixed when it was imported;
    each call returns a fresh copy that the caller may change.
    """
    return copy.deepcopy(_collect())


@functools.lru_cache(maxsize=1)
def _collect() -> dict[str, Any]:
    return {
        "packages": {name: _version(name) for name in PACKAGES},
        "python": platform.python_version(),
        "platform": platform.platform(),
        "git": _git_state(Path(__file__).resolve().parent),
    }


def _version(distribution: str) -> str | None:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


def _git_state(package_dir: Path) -> dict[str, Any] | None:
    """The revision of the git checkout the package is imported from, or None if there is none."""
    # The package may be installed inside somebody else's repository (a venv in their project);
    # only report a revision if git actually tracks this package's own source.
    if _git(package_dir, "ls-files", "--error-unmatch", "__init__.py") is None:
        return None
    revision = _git(package_dir, "rev-parse", "HEAD")
    if revision is None:
        return None
    # Untracked files are left out: they are mostly outputs, and scanning them can be slow.
    status = _git(package_dir, "status", "--porcelain", "--untracked-files=no")
    diff = _git(package_dir, "diff", "HEAD", "--no-color", "--no-ext-diff")
    return {
        "revision": revision,
        "dirty": None if status is None else bool(status),
        "diff_sha256": None if diff is None else hashlib.sha256(diff.encode()).hexdigest(),
    }


def _git(cwd: Path, *args: str) -> str | None:
    """Run one git command; its stripped stdout, or None if git is missing or it fails."""
    try:
        done = subprocess.run(
            ["git", *args],
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=_GIT_TIMEOUT_S,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


if __name__ == "__main__":  # pragma: no cover - a quick look: python -m skilltransfer.provenance
    import json

    json.dump(provenance(), sys.stdout, indent=2)
    print()

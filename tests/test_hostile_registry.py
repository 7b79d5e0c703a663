"""The registry under hostile input and faults: links, foreign files, a lost or damaged index,
a read-only copy, irregular and oversized files, a full disk, careless removals, crashes inside
a save, and concurrent periodic savers.

Each case ends in one clean line or is handled safely; none deletes or rewrites what it should
not, none touches the `outside` folder, none hangs (the cases that could are run in a child
process with a timeout).
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hostile_support import (
    Outside,
    assert_one_line_error,
    cli_in_child,
    contents,
    run_cli,
    save_simple,
    tree,
)
from safetensors.torch import save as save_safetensors

from skilltransfer.errors import UserError
from skilltransfer.registry import Registry, commits, housekeeping, store
from skilltransfer.safefile import sha256


@pytest.fixture
def registry(tmp_path: Path) -> Registry:
    return Registry(tmp_path / "registry")


@pytest.fixture
def outside(tmp_path: Path):
    folder = Outside(tmp_path / "outside")
    yield folder
    assert folder.untouched(), "a file outside the registry was touched"


@pytest.fixture
def saved(registry: Registry) -> dict:
    """Three checkpoints, and what they hold: the registry every case starts from."""
    save_simple(registry, "walker", 1.0)
    save_simple(registry, "walker", 2.0)
    save_simple(registry, "cheetah", 3.0)
    return contents(registry)


# ------------------------------------------------------------------- links and foreign files


@pytest.mark.parametrize("area", ["staging", "trash", "previous", ".registry"])
def test_a_linked_internal_folder_is_never_followed(registry, saved, outside, area):
    internal = registry.root / ".registry"
    target = internal if area == ".registry" else internal / area
    if area == ".registry":
        shutil.move(str(internal), str(registry.root.parent / "moved-internal"))
    elif target.exists():
        shutil.rmtree(target)
    target.symlink_to(outside.root, target_is_directory=True)

    with pytest.raises(UserError, match="symbolic link"):
        if area == "previous":
            registry.save("walker", {"q/net.0.weight": torch.ones(3, 2)}, {}, version=2)
        elif area == "trash":
            registry.remove("walker@v2")
        else:
            save_simple(registry, "walker", 9.0)
    if area != ".registry":
        assert contents(registry) == saved
    else:
        with pytest.raises(UserError, match="symbolic link"):
            registry.list()


def test_a_linked_orphans_folder_is_harmless(registry, saved, outside):
    orphans = registry.root / ".registry" / "orphans"
    orphans.symlink_to(outside.root, target_is_directory=True)
    save_simple(registry, "walker", 4.0)
    assert len(contents(registry)) == len(saved) + 1


def test_cleanup_deletes_only_names_the_registry_makes(registry, saved, outside):
    internal = registry.root / ".registry"
    (internal / "staging").mkdir(exist_ok=True)
    (internal / "trash").mkdir(exist_ok=True)
    foreign = [
        internal / "staging" / "notes.txt",
        internal / "staging" / "my-folder",
        internal / "trash" / "precious",
        internal / "trash" / "replaced.notours",
    ]
    foreign[0].write_text("mine")
    for folder in foreign[1:]:
        folder.mkdir()
        (folder / "file").write_text("mine")
    # A dead writer's staging folder (pid that cannot exist) is ours to delete ...
    dead = internal / "staging" / f"walker@999999999@{housekeeping.HOST}@{'a' * 32}"
    dead.mkdir()
    # ... and so is a link with one of our names, which is unlinked, never followed.
    link = internal / "staging" / f"walker@999999998@{housekeeping.HOST}@{'b' * 32}"
    link.symlink_to(outside.root, target_is_directory=True)
    trash_link = internal / "trash" / ("c" * 32)
    trash_link.symlink_to(outside.root, target_is_directory=True)

    save_simple(registry, "walker", 5.0)
    assert all(path.exists() for path in foreign)
    assert not dead.exists() and not os.path.lexists(link) and not os.path.lexists(trash_link)
    assert len(contents(registry)) == len(saved) + 1


def test_a_linked_checkpoint_name_folder_is_refused(registry, outside):
    save_simple(registry, "walker", 1.0)
    # NAME/ swapped for a link to a folder elsewhere: neither saves nor loads go through it.
    moved = registry.root.parent / "walker-moved"
    shutil.move(str(registry.root / "walker"), str(moved))
    (registry.root / "walker").symlink_to(outside.root, target_is_directory=True)
    with pytest.raises(UserError, match="symbolic link"):
        save_simple(registry, "walker", 2.0)
    with pytest.raises(UserError, match="symbolic link"):
        registry.load("walker@v1")
    with pytest.raises(UserError, match="symbolic link"):
        registry.remove("walker@v1")
    assert (moved / "v1" / "weights.safetensors").is_file()


# ------------------------------------------------------------------- a lost or damaged index


def zero_page(path: Path, page: int) -> None:
    size = sqlite3.connect(path).execute("PRAGMA page_size").fetchone()[0]
    with open(path, "r+b") as file:
        file.seek(page * size)
        file.write(b"\0" * size)


def checkpoint_page_count(path: Path) -> int:
    return sqlite3.connect(path).execute("PRAGMA page_count").fetchone()[0]


DAMAGE = {
    "deleted": lambda path: path.unlink(),
    "emptied": lambda path: path.write_bytes(b""),
    "cut in half": lambda path: path.write_bytes(path.read_bytes()[: path.stat().st_size // 2]),
    "zeroed page": lambda path: zero_page(path, checkpoint_page_count(path) - 1),
    "garbage": lambda path: path.write_bytes(b"not a database " * 500),
}


def checkpoint_index(registry: Registry) -> Path:
    """The index with its write-ahead log merged in, so damage to the file is damage to all."""
    conn = sqlite3.connect(registry.index_path)
    conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    conn.execute("PRAGMA journal_mode = DELETE")
    conn.close()
    return registry.index_path


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_index_damage_loses_nothing_and_reindex_restores_it(
    registry, saved, outside, capsys, damage
):
    folders = tree(registry.root / "walker"), tree(registry.root / "cheetah")
    DAMAGE[damage](checkpoint_index(registry))
    root = str(registry.root)

    # Readers never see "empty": one line that names reindex.
    for argv in (["list"], ["show", "walker"], ["verify"]):
        code, out, err = run_cli(capsys, "checkpoints", "--registry", root, *argv)
        assert_one_line_error(code, err, "reindex")
    # A save either fails in one line or takes a number no folder on disk has; either way no
    # checkpoint folder is moved or rewritten.
    try:
        fresh = save_simple(registry, "walker", 7.0)
    except UserError as error:
        assert "reindex" in str(error)
        fresh = None
    else:
        assert fresh.version == 3  # above v1 and v2 on disk, whatever the index forgot
    assert tree(registry.root / "cheetah") == folders[1]
    walker = tree(registry.root / "walker")
    assert {k: v for k, v in walker.items() if not k.startswith("v3")} == folders[0]

    code, out, err = run_cli(capsys, "checkpoints", "--registry", root, "reindex")
    assert code == 0 and "index rebuilt" in out
    restored = contents(registry)
    assert {ref: restored[ref] for ref in saved} == saved
    assert set(restored) == set(saved) | ({"walker@v3"} if fresh else set())
    assert save_simple(registry, "walker", 8.0).version == (4 if fresh else 3)
    assert all(not problems for _, problems in registry.verify())


@pytest.mark.parametrize(
    "sql",
    [
        "UPDATE checkpoints SET metadata = 42",
        "UPDATE checkpoints SET metadata = '{not json'",
        "UPDATE checkpoints SET metadata = '[1, 2]'",
        "UPDATE checkpoints SET version = 'one' WHERE name = 'cheetah'",
        "UPDATE names SET last_version = 'many'",
        "DROP TABLE names",
        "PRAGMA user_version = 99",
    ],
)
def test_malformed_index_rows_are_one_line_errors(registry, saved, outside, capsys, sql):
    conn = sqlite3.connect(registry.index_path, isolation_level=None)
    conn.execute(sql)
    conn.close()
    root = str(registry.root)
    failed = 0
    for argv in (["list"], ["show", "walker@v1"], ["verify"]):
        code, out, err = run_cli(capsys, "checkpoints", "--registry", root, *argv)
        if argv == ["verify"] and code == 1:  # verify's own verdict: a FAILED line per version
            assert "FAILED" in out and "Traceback" not in err, (out, err)
            failed += 1
        elif code:
            assert_one_line_error(code, err)
            failed += 1
        else:  # a damaged version is skipped in one line, the others still listed
            assert "Traceback" not in err and all(
                line.startswith(("skipped ", "note: ")) for line in err.splitlines()
            ), err
    try:
        save_simple(registry, "walker", 9.0)
    except UserError as error:
        assert "\n" not in str(error)
        failed += 1
    assert failed  # each of these damages shows somewhere, always in one line
    for name in ("walker", "cheetah"):
        assert (registry.root / name / "v1" / "weights.safetensors").is_file()


def test_versions_are_allocated_above_folders_the_index_does_not_know(registry, outside):
    save_simple(registry, "walker", 1.0)
    shutil.copytree(registry.root / "walker" / "v1", registry.root / "walker" / "v7")
    before = tree(registry.root / "walker" / "v7")
    assert save_simple(registry, "walker", 2.0).version == 8
    assert tree(registry.root / "walker" / "v7") == before
    assert registry.unindexed() == [registry.root / "walker" / "v7"]


READ_ONLY_CHILD = """
import sys, json
from skilltransfer.registry import Registry
registry = Registry(sys.argv[1])
listed = [c.ref for c in registry.list()]
shown = registry.resolve("walker@v1").metadata["task"]
verified = [(c.ref, p) for c, p in registry.verify()]
tensors, _ = registry.load("walker")
try:
    registry.save("walker", tensors, {})
    refused = None
except Exception as error:
    refused = type(error).__name__ + ": " + str(error)
print(json.dumps({"listed": listed, "shown": shown, "verified": verified,
                  "weight": float(tensors["q/net.0.weight"][0, 0]), "refused": refused}))
"""


def read_only(folder: Path):
    """Make `folder` read-only for everyone, root included: (how, undo), or None if we cannot.

    A read-only bind mount is what a registry on a read-only filesystem sees; failing that,
    the immutable attribute (chattr +i) on every entry.
    """
    view = folder.parent / (folder.name + "-ro")
    view.mkdir()
    mounted = subprocess.run(["mount", "--bind", str(folder), str(view)], capture_output=True)
    if mounted.returncode == 0:
        remount = ["mount", "-o", "remount,ro,bind", str(view)]
        if subprocess.run(remount, capture_output=True).returncode == 0:
            return view, lambda: subprocess.run(["umount", str(view)], check=True)
        subprocess.run(["umount", str(view)], check=True)
    view.rmdir()
    entries = [str(p) for p in folder.rglob("*")] + [str(folder)]
    if shutil.which("chattr") and subprocess.run(["chattr", "+i", *entries]).returncode == 0:
        return folder, lambda: subprocess.run(["chattr", "-i", *entries], check=True)
    return None


def test_a_read_only_registry_lists_shows_verifies_and_loads(tmp_path, outside):
    registry = Registry(tmp_path / "registry")
    save_simple(registry, "walker", 1.0)
    save_simple(registry, "walker", 2.0)
    for suffix in ("-wal", "-shm"):  # as the last writer leaves it: no -shm to lean on
        Path(str(registry.index_path) + suffix).unlink(missing_ok=True)
    made = read_only(registry.root) if os.geteuid() == 0 else None
    if made is None:
        if os.geteuid() == 0:
            pytest.skip("cannot make a folder read-only for root here")
        for dirpath, _, filenames in os.walk(registry.root):
            os.chmod(dirpath, 0o555)
            for name in filenames:
                os.chmod(Path(dirpath) / name, 0o444)
        made = registry.root, lambda: [os.chmod(d, 0o755) for d, _, _ in os.walk(registry.root)]
    view, undo = made
    try:
        before = tree(view)
        done = subprocess.run(
            [sys.executable, "-c", READ_ONLY_CHILD, str(view)],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
        result = json.loads(done.stdout)
        assert result["listed"] == ["walker@v1", "walker@v2"]
        assert result["shown"] == "multigoal"
        assert result["verified"] == [["walker@v1", []], ["walker@v2", []]]
        assert result["weight"] == 2.0
        assert result["refused"].startswith("UserError") and "\n" not in result["refused"]
        assert tree(view) == before
    finally:
        undo()
        if view != registry.root:
            view.rmdir()


# ----------------------------------------------------------------------- untrusted files


def forged_folder(path: Path, tensors: dict, **extra) -> Path:
    """A checkpoint folder outside any registry whose hashes agree with its content."""
    path.mkdir(parents=True)
    weights = save_safetensors(tensors)
    (path / "weights.safetensors").write_bytes(weights)
    metadata = {
        "name": "forged",
        "version": 1,
        "files": {"weights.safetensors": sha256(weights)},
        "file_bytes": {"weights.safetensors": len(weights)},
        **extra,
    }
    (path / "metadata.json").write_text(json.dumps(metadata))
    return path


def swap_in(checkpoint_path: Path, kind: str, outside: Outside) -> Path:
    """Replace the weights file of a checkpoint by something that is not a regular file."""
    weights = checkpoint_path / "weights.safetensors"
    weights.unlink()
    if kind == "link to /dev/zero":
        weights.symlink_to("/dev/zero")
    elif kind == "fifo":
        os.mkfifo(weights)
    elif kind == "folder":
        weights.mkdir()
    elif kind == "link to an outside file":
        weights.symlink_to(outside.root / "keep.txt")
    return weights


@pytest.mark.parametrize("kind", ["link to /dev/zero", "fifo", "folder", "link to an outside file"])
def test_irregular_weights_are_refused_without_reading_them(registry, outside, kind):
    checkpoint = save_simple(registry, "walker", 1.0)
    swap_in(checkpoint.path, kind, outside)
    root = str(registry.root)
    verified = cli_in_child("checkpoints", "--registry", root, "verify")
    assert verified.returncode == 1 and "FAILED  walker@v1" in verified.stdout
    assert "weights.safetensors" in verified.stdout and "Traceback" not in verified.stderr
    loaded = cli_in_child("checkpoints", "--registry", root, "show", "walker")
    assert loaded.returncode == 0  # showing reads the index only
    code = subprocess.run(
        [sys.executable, "-c", "import sys; from skilltransfer.cli import main; "
         "from skilltransfer.registry import Registry\n"
         "try:\n    Registry(sys.argv[1]).load('walker')\nexcept Exception as e:\n"
         "    print(type(e).__name__, e); sys.exit(3)", root],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert code.returncode == 3 and code.stdout.startswith("UserError"), code.stdout


@pytest.mark.parametrize("kind", ["link to /dev/zero", "fifo"])
def test_irregular_metadata_in_a_folder_named_by_path_is_refused(tmp_path, outside, kind):
    folder = forged_folder(tmp_path / "elsewhere", {"w": torch.ones(2)})
    (folder / "metadata.json").unlink()
    if kind == "fifo":
        os.mkfifo(folder / "metadata.json")
    else:
        (folder / "metadata.json").symlink_to("/dev/zero")
    done = cli_in_child("checkpoints", "--registry", str(tmp_path / "r"), "show", str(folder))
    assert done.returncode == 2 and "metadata.json" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr


def test_a_huge_file_is_refused_by_its_size_before_hashing(tmp_path, outside, monkeypatch):
    folder = forged_folder(tmp_path / "elsewhere", {"w": torch.ones(2)})
    with open(folder / "weights.safetensors", "r+b") as file:
        file.truncate(6 << 30)  # sparse: 6 GiB claimed, nothing written
    metadata = json.loads((folder / "metadata.json").read_text())
    metadata["file_bytes"]["weights.safetensors"] = 6 << 30
    (folder / "metadata.json").write_text(json.dumps(metadata))
    read_bytes = []
    real_read = os.read

    def counted_read(fd: int, n: int) -> bytes:
        chunk = real_read(fd, n)
        read_bytes.append(len(chunk))
        return chunk

    monkeypatch.setattr(os, "read", counted_read)
    with pytest.raises(UserError, match="more than the limit"):
        Registry(tmp_path / "r").load(str(folder))
    monkeypatch.undo()
    assert sum(read_bytes) < 1 << 20  # the metadata at most: not one byte of the 6 GiB hashed


def test_deeply_nested_metadata_is_refused_in_one_line(tmp_path, outside, capsys):
    folder = forged_folder(tmp_path / "elsewhere", {"w": torch.ones(2)})
    (folder / "metadata.json").write_text("[" * 100_000 + "]" * 100_000)
    code, _, err = run_cli(
        capsys, "checkpoints", "--registry", str(tmp_path / "r"), "show", str(folder)
    )
    assert_one_line_error(code, err, "not valid JSON")


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_weights_are_refused_on_load_and_on_save(registry, tmp_path, outside, bad):
    folder = forged_folder(tmp_path / "elsewhere", {"w": torch.tensor([1.0, bad])})
    with pytest.raises(UserError, match="non-finite weights"):
        registry.load(str(folder))
    with pytest.raises(UserError, match="non-finite weights"):
        registry.save("walker", {"w": torch.tensor([bad])}, {})
    assert registry.list() == []


# ------------------------------------------------------------------------ full disk and faults


def test_a_full_disk_is_one_line_and_changes_nothing(registry, saved, outside, monkeypatch):
    from skilltransfer import safefile

    real = safefile.write_new_file
    calls = {"n": 0}

    def full_disk(path, data):
        calls["n"] += 1
        if path.name == "metadata.json":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        real(path, data)

    monkeypatch.setattr(store, "write_new_file", full_disk)  # the weights
    monkeypatch.setattr(commits, "write_new_file", full_disk)  # the metadata, under the lock
    before = tree(registry.root)
    for version in (None, 2):
        with pytest.raises(UserError, match="No space left on device.*nothing in the registry"):
            registry.save("walker", {"q/net.0.weight": torch.ones(3, 2)}, {}, version=version)
    assert calls["n"] >= 2
    after = tree(registry.root)
    assert {k: v for k, v in after.items() if "staging" not in k and "trash" not in k} == {
        k: v for k, v in before.items() if "staging" not in k and "trash" not in k
    }
    assert not list((registry.root / ".registry" / "staging").iterdir())
    assert contents(registry) == saved


FILE_TOO_LARGE_CHILD = """
import resource, signal, sys, torch
from skilltransfer import cli
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # then writes fail with EFBIG, as on a full disk
from skilltransfer.registry import Registry
registry = Registry(sys.argv[1])
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
try:
    registry.save("walker", {"q/net.0.weight": torch.ones(4096)}, {"task": "multigoal"})
except Exception as error:
    print(type(error).__name__, error)
"""


def test_a_real_write_error_is_one_line_and_changes_nothing(registry, saved, outside):
    before = contents(registry)
    done = subprocess.run(
        [sys.executable, "-c", FILE_TOO_LARGE_CHILD, str(registry.root)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.stdout.startswith("UserError") and "File too large" in done.stdout, done
    assert len(done.stdout.strip().splitlines()) == 1
    assert contents(registry) == before
    assert not list((registry.root / ".registry" / "staging").iterdir())


@pytest.mark.parametrize("point", ["renamed", "swapping"])
def test_a_save_that_fails_inside_its_transaction_undoes_its_moves(registry, saved, outside, point):
    def fail_here(name, path):
        if name == point:
            raise RuntimeError(f"fault at {point}")

    before = tree(registry.root / "walker")
    commits._fault_hook = fail_here
    try:
        with pytest.raises(RuntimeError, match="fault at"):
            version = None if point == "renamed" else 2
            registry.save("walker", {"q/net.0.weight": torch.ones(3, 2)}, {}, version=version)
    finally:
        commits._fault_hook = None
    assert tree(registry.root / "walker") == before  # v2 back in place, no v3 left behind
    assert contents(registry) == saved


# ------------------------------------------------------------------------ careless removals


def test_rm_needs_a_version_and_refuses_parents(registry, outside, capsys):
    save_simple(registry, "base", 1.0)
    save_simple(registry, "base", 2.0)
    save_simple(registry, "ft", 3.0, parent="base@v2")
    root = str(registry.root)
    code, _, err = run_cli(capsys, "checkpoints", "--registry", root, "rm", "base")
    assert_one_line_error(code, err, "base@v1, base@v2", "--all")
    code, _, err = run_cli(capsys, "checkpoints", "--registry", root, "rm", "base@latest")
    assert_one_line_error(code, err, "NAME@vN")
    code, _, err = run_cli(capsys, "checkpoints", "--registry", root, "rm", "base@v2")
    assert_one_line_error(code, err, "parent of ft@v1", "--force")
    code, _, err = run_cli(capsys, "checkpoints", "--registry", root, "rm", "base", "--all")
    assert_one_line_error(code, err, "parent of ft@v1")
    assert [c.ref for c in registry.list()] == ["base@v1", "base@v2", "ft@v1"]

    code, out, _ = run_cli(capsys, "checkpoints", "--registry", root, "rm", "ft", "--all")
    assert code == 0 and "removed ft@v1" in out
    code, out, _ = run_cli(capsys, "checkpoints", "--registry", root, "rm", "base", "--all")
    assert code == 0 and "removed base@v1" in out and "removed base@v2" in out
    assert registry.list() == []
    save_simple(registry, "base", 4.0)
    save_simple(registry, "ft", 5.0, parent="base@v3")
    code, _, err = run_cli(capsys, "checkpoints", "--registry", root, "rm", "base@v3", "--force")
    assert code == 0 and "ft@v2 names base@v3 as parent" in err


def test_a_finished_checkpoint_is_never_replaced(registry, outside):
    registry.save("run", {"w": torch.ones(2)}, {"complete": True})
    with pytest.raises(UserError, match="finished or kept checkpoint and is never rewritten"):
        registry.save("run", {"w": torch.zeros(2)}, {"complete": True}, version=1)
    tensors, _ = registry.load("run@v1")
    assert torch.all(tensors["w"] == 1)


# ------------------------------------------------------------------- concurrent periodic saves

PERIODIC_SAVER = """
import sys, time, pathlib, torch
from skilltransfer.provenance import provenance
from skilltransfer.registry import Registry
root, start = sys.argv[1], pathlib.Path(sys.argv[2])
seed, saves = int(sys.argv[3]), int(sys.argv[4])
registry = Registry(root)
provenance()
pathlib.Path(f"{start}.ready-{seed}").touch()
while not start.exists():
    time.sleep(0.002)
version = None
for step in range(saves):  # a run with train.save_interval: one version, replaced
    final = step == saves - 1
    w = torch.full((256,), float(seed * 1000 + step))
    checkpoint = registry.save("sweep", {"w": w}, {"seed": seed, "step": step, "complete": final},
                               version=version)
    version = checkpoint.version
print(version)
"""


@pytest.mark.slow  # ~13 s; test_registry's concurrent writers test stays in the default suite
def test_concurrent_writers_with_periodic_saves(registry, tmp_path, outside):
    writers, saves = 4, 15
    start = tmp_path / "start"
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-c",
                PERIODIC_SAVER,
                str(registry.root),
                str(start),
                str(seed),
                str(saves),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        for seed in range(writers)
    ]
    deadline = time.monotonic() + 120
    while not all((tmp_path / f"start.ready-{seed}").exists() for seed in range(writers)):
        assert time.monotonic() < deadline and all(p.poll() is None for p in procs)
        time.sleep(0.01)
    start.touch()
    versions = []
    while any(p.poll() is None for p in procs):  # readers race the writers meanwhile
        for checkpoint in registry.list():
            tensors, loaded = registry.load(checkpoint.ref)
            meta = loaded.metadata
            assert torch.all(tensors["w"] == meta["seed"] * 1000 + meta["step"])
    for proc in procs:
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        versions.append(int(out))
    assert sorted(versions) == list(range(1, writers + 1))
    finished = registry.list()
    assert [c.version for c in finished] == list(range(1, writers + 1))
    assert all(c.metadata["complete"] is True and c.metadata["step"] == saves - 1 for c in finished)
    assert all(not problems for _, problems in registry.verify())
    assert not list((registry.root / ".registry" / "previous").iterdir())


# ------------------------------------------------------------ one damaged entry among many

DAMAGES = {
    "lone surrogate": lambda text: text.replace('"task": "multigoal"', '"task": "\\ud800"'),
    "eval_returns object": lambda text: text.replace(
        '"parent": null', '"parent": null, "eval_returns": {"return_mean": 1}'
    ),
    "utf-16": lambda text: text,  # encoded as UTF-16 below
}


def hand_copy(registry: Registry, version: int, damage: str) -> Path:
    """walker@v1 copied by hand to walker/vN, its metadata.json renamed and then damaged."""
    folder = registry.root / "walker" / f"v{version}"
    shutil.copytree(registry.root / "walker" / "v1", folder)
    text = (folder / "metadata.json").read_text()
    text = DAMAGES[damage](text.replace('"version": 1', f'"version": {version}'))
    encoding = "utf-16" if damage == "utf-16" else "utf-8"
    (folder / "metadata.json").write_bytes(text.encode(encoding, "surrogatepass"))
    return folder


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_a_damaged_hand_copied_version_is_skipped_by_reindex(
    registry, saved, outside, capsys, damage
):
    hand_copy(registry, 5, damage)
    root = str(registry.root)
    code, out, err = run_cli(capsys, "checkpoints", "--registry", root, "reindex")
    assert code == 0, err
    assert "index rebuilt: 3 checkpoints, 1 folders skipped" in out
    assert len(err.splitlines()) == 1 and "walker/v5" in err, err
    code, out, err = run_cli(capsys, "checkpoints", "--registry", root, "list")
    assert code == 0 and "cheetah" in out and "Traceback" not in err
    assert contents(registry) == saved


@pytest.mark.parametrize("damage", ["lone surrogate", "eval_returns object"])
def test_a_damaged_index_row_is_skipped_by_every_command_and_can_be_removed(
    registry, saved, outside, capsys, damage
):
    """An index written before these checks may hold such a row: list, show, lineage, verify
    and rm name it in one line each and go on with the others."""
    folder = hand_copy(registry, 5, damage)
    text = (folder / "metadata.json").read_bytes().decode("utf-8", "surrogatepass")
    conn = sqlite3.connect(registry.index_path, isolation_level=None)
    conn.execute("INSERT INTO checkpoints VALUES ('walker', 5, 1, ?, ?)", (text, "0" * 64))
    conn.close()
    root = ["checkpoints", "--registry", str(registry.root)]
    code, out, err = run_cli(capsys, *root, "list")
    assert code == 0 and "cheetah" in out and "walker" in out, (out, err)
    assert err.count("skipped walker@v5") == 1 and "Traceback" not in err, err
    code, _, err = run_cli(capsys, *root, "show", "walker@v5")
    assert_one_line_error(code, err, "walker@v5 has damaged metadata")
    code, out, err = run_cli(capsys, *root, "lineage", "walker@v2")
    assert code == 0 and "walker@v2" in out and "Traceback" not in err, err
    code, out, _ = run_cli(capsys, *root, "verify")
    assert code == 1 and "FAILED  walker@v5" in out and "ok      cheetah@v1" in out
    code, out, err = run_cli(capsys, *root, "rm", "walker@v5")
    assert code == 0 and "removed walker@v5" in out, err
    assert not folder.exists() and contents(registry) == saved


def test_a_version_beyond_sqlite_integers_is_one_line(registry, saved, outside, capsys):
    code, _, err = run_cli(
        capsys, "checkpoints", "--registry", str(registry.root), "show", "walker@v" + "9" * 20
    )
    assert_one_line_error(code, err, "too large", str(2**63 - 1))

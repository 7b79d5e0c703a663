"""The raw run folders of one experiment of docs/results/ as one archive beside its reports.

    python benchmarks/results_archive.py unpack EXPERIMENT DEST   # e.g. DEST = docs/results/E
    python benchmarks/results_archive.py pack EXPERIMENT [--source DIR] [--drop-missing]
    python benchmarks/results_archive.py verify [EXPERIMENT ...]  # default: every archive
    python benchmarks/results_archive.py scrub FILE ...           # machine paths, in place

docs/results/<experiment>/ keeps what a reader needs (reports, figures, summaries, plans,
README.md and runs.csv, one row per run); the run folders themselves are in
`runs.tar.xz` beside them, with `runs.sha256` (sha256sum's format, one line per member, names
relative to the experiment folder). Unpacking into docs/results/<experiment> puts every file
back where the reports and docs/results.md name it (`<sweep>/runs/<n>/run.json`,
`report/configs/<arm>/seed_<n>/`, `runs/<task>/<label>/<overrides>__seed=N/` for the learning
benchmark), so `skilltransfer compare-transfer --runs ...` and `benchmarks/learning.py
--report-only` rebuild from them as before.

What a member is (RAW_NAMES): the files a run folder's readers use (run.json, eval.csv,
metrics.csv, config.yaml, final_eval.json, eval_modes.json) and Hydra's multirun.yaml; never a
hidden folder (.hydra/, .submitit/), a checkpoint, a replay buffer, rollouts or a log.

Absolute paths of the machines the runs came from are rewritten in every member (SCRUB):
`/work/<checkout>/rest` -> `rest` (relative to the checkout the run was made in; the checkout
itself -> `.`), `/home/<user>/`, `/Users/<user>/` and `/root/` -> `~/`, `/tmp/` -> `tmp/` (a
folder of the current directory: commands stay runnable as written). A member that still holds
one is refused.

The archive is deterministic: members sorted by name, regular files only, mode 0644, owner 0,
mtime 0, PAX format, xz preset 9; packing the same files twice gives the same bytes. Unpacking
checks every member against runs.sha256 before it writes anything, and refuses links,
directories or devices, absolute names, `..`, names not in the list and files in DEST that
differ (`--force` overwrites them). Standard library only.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import lzma
import re
import sys
import tarfile
from pathlib import Path, PurePosixPath

REPO = Path(__file__).resolve().parent.parent
RESULTS = REPO / "docs" / "results"
ARCHIVE = "runs.tar.xz"
SHA_LIST = "runs.sha256"
TABLE = "runs.csv"
RAW_NAMES = frozenset(
    {
        "run.json",
        "eval.csv",
        "metrics.csv",
        "config.yaml",
        "final_eval.json",
        "eval_modes.json",
        "multirun.yaml",
    }
)
# The rewrites of SCRUB, in order; MACHINE_PATH is what must not remain.
SCRUB = (
    (re.compile(r"(?<![\w.~-])/work/[\w.+@-]+/"), ""),
    (re.compile(r"(?<![\w.~-])/work/[\w.+@-]+(?![\w/])"), "."),
    (re.compile(r"(?<![\w.~-])/(?:home|Users)/[\w.+@-]+/"), "~/"),
    (re.compile(r"(?<![\w.~-])/root/"), "~/"),
    (re.compile(r"(?<![\w.~-])/tmp/"), "tmp/"),
)
MACHINE_PATH = re.compile(r"(?<![\w.~-])/(?:work|home|Users|root|tmp)/|\b[A-Za-z]:\\")
TABLE_COLUMNS = [
    "arm",
    "role",
    "seed",
    "task",
    "evaluations",
    "last_env_steps",
    "first_return",
    "final_return",
    "best_return",
    "final_eval_return",
    "final_eval_episodes",
    "fresh_deterministic",
    "fresh_stochastic",
    "folder",  # where the run sits in the archive (the sweep's own folder names; see README)
]


class ArchiveError(Exception):
    """A refusal: printed as one line, exit status 1."""


def scrub(text: str) -> str:
    """`text` with the machine paths rewritten (see the module's docstring)."""
    for pattern, replacement in SCRUB:
        text = pattern.sub(replacement, text)
    return text


def _safe_name(name: str) -> PurePosixPath:
    """A member name as a relative path, or ArchiveError: no absolute name, no `..`, no `\\`."""
    path = PurePosixPath(name)
    if (
        not name
        or "\\" in name
        or path.is_absolute()
        or re.match(r"[A-Za-z]:", name)
        or any(part in ("", ".", "..") for part in name.split("/"))
    ):
        raise ArchiveError(f"refused member name {name!r}: absolute, empty or with '..'")
    return path


def raw_files(folder: Path) -> list[str]:
    """The member names under `folder` (sorted): RAW_NAMES outside hidden folders; links are
    refused."""
    names = []
    for path in sorted(folder.rglob("*")):
        relative = path.relative_to(folder)
        if any(part.startswith(".") for part in relative.parts):
            continue
        if path.is_symlink():
            raise ArchiveError(f"refused {path}: a link")
        if path.is_file() and path.name in RAW_NAMES:
            names.append(relative.as_posix())
    return names


def _read_list(path: Path) -> dict[str, str]:
    """runs.sha256 as {member: sha256}."""
    digests: dict[str, str] = {}
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        match = re.fullmatch(r"([0-9a-f]{64})  (.+)", line)
        if not match:
            raise ArchiveError(f"{path} line {number}: not '<sha256>  <name>'")
        digest, name = match.groups()
        _safe_name(name)
        if name in digests:
            raise ArchiveError(f"{path} line {number}: {name} listed twice")
        digests[name] = digest
    return digests


def read_archive(experiment_dir: Path) -> dict[str, bytes]:
    """Every member of the experiment's archive, checked against its sha256 list."""
    archive, listing = experiment_dir / ARCHIVE, experiment_dir / SHA_LIST
    for path in (archive, listing):
        if not path.is_file():
            raise ArchiveError(f"missing {path}")
    digests = _read_list(listing)
    members: dict[str, bytes] = {}
    with tarfile.open(archive, "r:xz") as tar:
        for info in tar:
            _safe_name(info.name)
            if not info.isreg():
                raise ArchiveError(f"refused member {info.name}: not a regular file")
            if info.name in members:
                raise ArchiveError(f"refused member {info.name}: in the archive twice")
            if info.name not in digests:
                raise ArchiveError(f"refused member {info.name}: not in {SHA_LIST}")
            handle = tar.extractfile(info)
            assert handle is not None  # a regular file
            data = handle.read()
            if hashlib.sha256(data).hexdigest() != digests[info.name]:
                raise ArchiveError(f"{info.name}: sha256 differs from {SHA_LIST}")
            members[info.name] = data
    missing = sorted(set(digests) - set(members))
    if missing:
        raise ArchiveError(f"{len(missing)} members of {SHA_LIST} not in {ARCHIVE}: {missing[0]}")
    return members


def write_archive(experiment_dir: Path, members: dict[str, bytes]) -> None:
    """runs.tar.xz and runs.sha256 of `members`, deterministically (see the docstring)."""
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w", format=tarfile.PAX_FORMAT) as tar:
        for name in sorted(members):
            info = tarfile.TarInfo(name)
            info.size, info.mtime, info.mode = len(members[name]), 0, 0o644
            info.uid = info.gid = 0
            info.uname = info.gname = ""
            tar.addfile(info, io.BytesIO(members[name]))
    packed = lzma.compress(buffer.getvalue(), format=lzma.FORMAT_XZ, preset=9)
    listing = "".join(
        f"{hashlib.sha256(members[name]).hexdigest()}  {name}\n" for name in sorted(members)
    )
    for filename, data in ((ARCHIVE, packed), (SHA_LIST, listing.encode())):
        _replace_file(experiment_dir / filename, data)


def _replace_file(path: Path, data: bytes) -> None:
    """Write `data` beside `path`, then rename it over `path`: a reader sees old or new, whole."""
    temporary = path.with_name(f".{path.name}.partial")
    temporary.write_bytes(data)
    temporary.replace(path)


def _number(value: float | None) -> str:
    return "" if value is None else f"{value:.2f}"


def _eval_returns(data: bytes) -> list[tuple[float, float]]:
    rows = csv.DictReader(io.StringIO(data.decode()))
    return [(float(row["env_steps"]), float(row["return_mean"])) for row in rows]


def _arm(folder: PurePosixPath, info: dict) -> tuple[str, str]:
    """(readable arm, role) of a run folder: the arm the run recorded for a comparison's runs,
    the variant (label and overrides) for the learning benchmark's, `pretrain <task>` for a
    pretraining run."""
    arm = str(info.get("arm", ""))
    if folder.parts[0] == "runs" and len(folder.parts) == 4:  # runs/<task>/<label>/<overrides>
        overrides = [p for p in folder.name.split("__") if p and not p.startswith("seed=")]
        return " ".join([folder.parts[2], *overrides]), str(info.get("role") or "scratch")
    if folder.parent.name == "runs":  # <sweep>/runs/<n>: one run of a comparison
        role = info.get("role") or ("scratch" if arm == "scratch" else "transferred")
        return arm, str(role)
    return f"pretrain {info.get('task')}", "pretrain"


def run_table(members: dict[str, bytes]) -> list[dict[str, str]]:
    """One row per run folder among `members` (not the report's config copies): identity and
    the evaluation returns: first, last and best of eval.csv, the mean of final_eval.json (a
    fresh evaluation of the final policy) and of eval_modes.json (the learning benchmark's
    deterministic and stochastic evaluation of the final checkpoint on fresh episodes)."""
    rows = []
    for name in sorted(members):
        path = PurePosixPath(name)
        if path.name != "run.json" or "configs" in path.parts:
            continue
        folder = path.parent
        eval_name = (folder / "eval.csv").as_posix()
        if eval_name not in members:
            continue
        info = json.loads(members[name])
        evaluations = _eval_returns(members[eval_name])
        steps, returns = [s for s, _ in evaluations], [r for _, r in evaluations]
        final_eval = members.get((folder / "final_eval.json").as_posix())
        fresh = json.loads(final_eval).get("returns") if final_eval else None
        modes_file = members.get((folder / "eval_modes.json").as_posix())
        modes = json.loads(modes_file) if modes_file else {}
        arm, role = _arm(folder, info)
        rows.append(
            {
                "folder": folder.as_posix(),
                "arm": arm,
                "role": role,
                "seed": str(info.get("seed", "")),
                "task": str(info.get("task", "")),
                "evaluations": str(len(returns)),
                "last_env_steps": str(int(steps[-1])) if steps else "",
                "first_return": _number(returns[0] if returns else None),
                "final_return": _number(returns[-1] if returns else None),
                "best_return": _number(max(returns) if returns else None),
                "final_eval_return": _number(sum(fresh) / len(fresh) if fresh else None),
                "final_eval_episodes": str(len(fresh)) if fresh else "",
                "fresh_deterministic": _number(modes.get("deterministic", {}).get("mean")),
                "fresh_stochastic": _number(modes.get("stochastic", {}).get("mean")),
            }
        )
    return rows


def write_table(experiment_dir: Path, members: dict[str, bytes]) -> int:
    rows = run_table(members)
    with (experiment_dir / TABLE).open("w", newline="") as file:
        writer = csv.DictWriter(file, TABLE_COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    return len(rows)


def pack(experiment: str, source: Path | None, drop_missing: bool) -> str:
    """The raw files of `source` (default: the experiment's folder) into its archive."""
    experiment_dir = RESULTS / experiment
    source = experiment_dir if source is None else source
    if not source.is_dir():
        raise ArchiveError(f"no folder {source}")
    experiment_dir.mkdir(parents=True, exist_ok=True)
    members: dict[str, bytes] = {}
    for name in raw_files(source):
        data = (source / name).read_bytes()
        try:
            text = scrub(data.decode())
        except UnicodeDecodeError:
            raise ArchiveError(f"{source / name}: not UTF-8 text") from None
        if MACHINE_PATH.search(text):
            raise ArchiveError(f"{source / name}: a machine path remains after the rewrite")
        members[name] = text.encode()
    if not members:
        raise ArchiveError(f"no run files ({', '.join(sorted(RAW_NAMES))}) under {source}")
    if (experiment_dir / ARCHIVE).exists() and not drop_missing:
        gone = sorted(set(_read_list(experiment_dir / SHA_LIST)) - set(members))
        if gone:
            raise ArchiveError(
                f"{len(gone)} members of the archive are not under {source} (e.g. {gone[0]}): "
                f"unpack it there first, or pass --drop-missing to leave them out"
            )
    write_archive(experiment_dir, members)
    runs = write_table(experiment_dir, members)
    size = (experiment_dir / ARCHIVE).stat().st_size
    return f"{experiment}: {len(members)} files, {runs} runs, {ARCHIVE} {size / 1e6:.2f} MB"


def unpack(experiment: str, dest: Path, force: bool) -> str:
    """The experiment's archive into `dest`, every member checked before anything is written."""
    members = read_archive(RESULTS / experiment)
    plan = []
    for name, data in sorted(members.items()):
        target = dest
        for part in PurePosixPath(name).parts:  # nothing below DEST may lead elsewhere
            target = target / part
            if target.is_symlink():
                raise ArchiveError(f"refused {target}: a link in the way")
        if target.exists() and not target.is_file():
            raise ArchiveError(f"refused {target}: exists and is not a file")
        if not force and target.is_file() and target.read_bytes() != data:
            raise ArchiveError(f"{target} exists and differs (pass --force to overwrite)")
        plan.append((target, data))
    written = 0
    for target, data in plan:
        if target.is_file() and target.read_bytes() == data:
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
        written += 1
    return f"{experiment}: {len(members)} files checked, {written} written under {dest}"


def experiments() -> list[str]:
    """Every folder of docs/results with an archive, nested ones (`transfer/<target>`) too."""
    return sorted(p.parent.relative_to(RESULTS).as_posix() for p in RESULTS.rglob(ARCHIVE))


def verify(names: list[str]) -> list[str]:
    """Each archive against its list and the path rule; its runs.csv against its runs."""
    lines = []
    for experiment in names or experiments():
        experiment_dir = RESULTS / experiment
        members = read_archive(experiment_dir)
        for name, data in members.items():
            if MACHINE_PATH.search(data.decode()):
                raise ArchiveError(f"{experiment}: {name} holds a machine path")
        with (experiment_dir / TABLE).open(newline="") as file:
            table = list(csv.DictReader(file))
        if table != run_table(members):
            raise ArchiveError(f"{experiment}: {TABLE} is not the archive's table (pack again)")
        lines.append(f"{experiment}: {len(members)} files, {len(table)} runs: ok")
    return lines


def scrub_file(path: Path) -> str:
    """Rewrite the machine paths in one text file, in place (atomically); what was done."""
    if path.is_symlink() or not path.is_file():
        raise ArchiveError(f"{path}: not a regular file")
    try:
        text = path.read_bytes().decode()  # bytes: line endings stay as they are
    except UnicodeDecodeError:
        return f"left {path} as it is (not UTF-8 text: an image or other binary)"
    scrubbed = scrub(text)
    if scrubbed == text:
        return f"{path}: no machine path"
    _replace_file(path, scrubbed.encode())
    return f"rewrote {path}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].strip())
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("pack", help="the raw files on disk into runs.tar.xz + runs.sha256")
    p.add_argument("experiment")
    p.add_argument("--source", type=Path, help="where the run folders are (default: beside)")
    p.add_argument("--drop-missing", action="store_true", help="leave out members not on disk")
    u = sub.add_parser("unpack", help="runs.tar.xz into DEST, each member checked")
    u.add_argument("experiment")
    u.add_argument("dest", type=Path)
    u.add_argument("--force", action="store_true", help="overwrite files that differ")
    v = sub.add_parser("verify", help="archives against their sha256 lists and runs.csv")
    v.add_argument("experiments", nargs="*")
    s = sub.add_parser("scrub", help="rewrite machine paths in these files, in place")
    s.add_argument("files", nargs="+", type=Path)
    args = parser.parse_args(argv)
    try:
        if args.command == "pack":
            print(pack(args.experiment, args.source, args.drop_missing))
        elif args.command == "unpack":
            print(unpack(args.experiment, args.dest, args.force))
        elif args.command == "verify":
            print("\n".join(verify(args.experiments)))
        else:
            for path in args.files:
                print(scrub_file(path))
    except ArchiveError as error:
        print(f"results_archive: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""A hostile-input probe of the CLI: cases that the test suites do not hold, each run as a user
would (a child process, a timeout, a scratch folder), classified from what came back.

    python benchmarks/hostile_probe.py [--markdown]

Each case prepares what it needs in a scratch folder, runs one `skilltransfer` command there
and is classified as:

* `clean`: the expected outcome: a refusal with exit code 2 and one line on stderr (warnings
  of other libraries aside), or success where success is right;
* `traceback`: Python's traceback reached the user;
* `hang`: no exit within the timeout;
* `multi-line`: refused, but in more than one line;
* `accepted`: exit 0 where a refusal was expected (silently wrong);
* `touched`: a file outside the scratch folder's run and registry changed (data loss risk).

Prints a table (Markdown with --markdown, for docs/hostile-input.md) and exits 1 unless every
case is clean.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
TIMEOUT = 90
TINY = ["steps=30", "train.min_replay=10", "eval.interval=30", "eval.episodes=1",
        "agent.hidden=[8,8]", "rollouts.eval=false", "threads=1"]  # fmt: skip


@dataclass
class Case:
    name: str
    argv: list[str]
    expect: str = "refused"  # or "ok"
    prepare: Callable[[Path], None] | None = None


def _file(path: str, data: bytes = b"x") -> Callable[[Path], None]:
    def make(root: Path) -> None:
        target = root / path
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)

    return make


def _symlink(path: str, to: str) -> Callable[[Path], None]:
    def make(root: Path) -> None:
        (root / path).parent.mkdir(parents=True, exist_ok=True)
        (root / path).symlink_to(to)

    return make


def _registry_with_linked_metadata(root: Path) -> None:
    folder = root / "reg" / "skill" / "v1"
    folder.mkdir(parents=True)
    (folder / "metadata.json").symlink_to("/etc/hostname")
    (folder / "weights.safetensors").write_bytes(b"\0" * 16)


CASES = [
    Case("run folder that is a symlink", ["pretrain", "task=multigoal", *TINY,
         "registry=reg", "hydra.run.dir=linked"], prepare=_symlink("linked", "/tmp")),
    Case("a registry root that is a dangling link", ["pretrain", "task=multigoal", *TINY,
         "registry=gone", "hydra.run.dir=run"], prepare=_symlink("gone", "nowhere/at/all")),
    Case("name with a newline", ["pretrain", "task=multigoal", *TINY, "name=a\nb",
         "registry=reg", "hydra.run.dir=run"]),
    Case("name with a slash", ["pretrain", "task=multigoal", *TINY, "name=a/b",
         "registry=reg", "hydra.run.dir=run"]),
    Case("name '..'", ["pretrain", "task=multigoal", *TINY, "name=..", "registry=reg",
         "hydra.run.dir=run"]),
    Case("registry is /dev/null", ["pretrain", "task=multigoal", *TINY,
         "registry=/dev/null", "hydra.run.dir=run"]),
    Case("registry is a file", ["pretrain", "task=multigoal", *TINY, "registry=afile",
         "hydra.run.dir=run"], prepare=_file("afile")),
    Case("episodes=0", ["evaluate", "--from", "nothing", "task=multigoal", "episodes=0",
         "registry=reg"]),
    Case("seed=-5", ["pretrain", "task=multigoal", *TINY, "seed=-5", "registry=reg",
         "hydra.run.dir=run"]),
    Case("steps=0", ["pretrain", "task=multigoal", "steps=0", "registry=reg",
         "hydra.run.dir=run"]),
    Case("agent.hidden=[]", ["pretrain", "task=multigoal", *TINY[:-3], "agent.hidden=[]",
         "registry=reg", "hydra.run.dir=run"]),
    Case("eval.episodes=1e9 (a float for an int)", ["pretrain", "task=multigoal",
         "eval.episodes=1e9", "registry=reg", "hydra.run.dir=run"]),
    Case("agent.svgd_particles=1", ["pretrain", "task=multigoal", *TINY,
         "agent.svgd_particles=1", "registry=reg", "hydra.run.dir=run"]),
    Case("--from a plain file", ["evaluate", "--from", "afile", "task=multigoal",
         "registry=reg"], prepare=_file("afile")),
    Case("--from a folder whose metadata.json links to /etc/hostname",
         ["evaluate", "--from", "reg/skill/v1", "task=multigoal", "registry=reg"],
         prepare=_registry_with_linked_metadata),
    Case("rollouts verify of an empty file", ["rollouts", "verify", "empty.mcap"],
         prepare=_file("empty.mcap", b"")),
    Case("rollouts replay of a file that is not MCAP", ["rollouts", "replay", "x.mcap",
         "--video", "out.mp4"], prepare=_file("x.mcap", b"PK\x03\x04 not mcap")),
    Case("rollouts verify of a folder link loop", ["rollouts", "verify", "loop"],
         prepare=_symlink("loop", "loop")),
    Case("compare-transfer --runs of a folder link loop", ["compare-transfer", "--runs",
         "loop"], prepare=_symlink("loop", "loop")),
    Case("checkpoints show of a bad reference", ["checkpoints", "--registry", "reg", "show",
         "x@v0"]),
    Case("an unknown command", ["pretrian", "task=multigoal"]),
    Case("task with a newline", ["pretrain", "task=multigoal\nx", "registry=reg",
         "hydra.run.dir=run"]),
    Case("a tiny pretrain (control: must succeed)", ["pretrain", "task=multigoal", *TINY,
         "name=ok", "registry=reg", "hydra.run.dir=run"], expect="ok"),
]  # fmt: skip


def snapshot(paths: list[Path]) -> dict[str, int]:
    out = {}
    for base in paths:
        for path in base.rglob("*") if base.is_dir() else [base]:
            with contextlib.suppress(OSError):
                out[str(path)] = path.lstat().st_mtime_ns
    return out


def run_case(case: Case, python: str) -> tuple[str, str]:
    root = Path(tempfile.mkdtemp(prefix="probe-"))
    outside = root.parent / f"{root.name}-outside"
    outside.mkdir()
    (outside / "keep.txt").write_text("must not change")
    try:
        if case.prepare is not None:
            case.prepare(root)
        before = snapshot([outside])
        env = {**os.environ, "PYTHONWARNINGS": "ignore"}
        try:
            done = subprocess.run(
                [python, "-m", "skilltransfer.cli", *case.argv],
                cwd=root, capture_output=True, text=True, timeout=TIMEOUT, env=env,
            )  # fmt: skip
        except subprocess.TimeoutExpired:
            return "hang", f"no exit in {TIMEOUT} s"
        if snapshot([outside]) != before:
            return "touched", "a file outside changed"
        lines = [
            line for line in done.stderr.splitlines()
            if line.strip() and "Warning" not in line and not line.startswith(" ")
        ]  # fmt: skip
        if "Traceback" in done.stderr:
            return "traceback", lines[-1] if lines else ""
        if case.expect == "ok":
            return ("clean", "exit 0") if done.returncode == 0 else ("refused", lines[-1])
        if done.returncode == 0:
            return "accepted", "exit 0"
        if len(lines) != 1:
            return "multi-line", " | ".join(lines)[:160]
        return "clean", f"exit {done.returncode}: {lines[0][:160]}"
    finally:
        for path in (root, outside):
            for sub in [path, *path.rglob("*")] if path.exists() else []:
                try:
                    if sub.is_dir() and not sub.is_symlink():
                        os.chmod(sub, 0o755)
                except OSError:
                    pass
            shutil.rmtree(path, ignore_errors=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--markdown", action="store_true")
    parser.add_argument("--python", default=sys.executable)
    args = parser.parse_args()
    results = [(case, *run_case(case, args.python)) for case in CASES]
    if args.markdown:
        print("| case | outcome | what came back |\n| --- | --- | --- |")
    for case, outcome, detail in results:
        detail = detail.replace("|", "\\|")
        print(f"| {case.name} | {outcome} | {detail} |" if args.markdown
              else f"{outcome:10} {case.name}: {detail}")  # fmt: skip
    bad = [r for r in results if r[1] != "clean"]
    print(f"\n{len(results) - len(bad)} clean, {len(bad)} not", file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

"""benchmarks/results_archive.py: the raw runs of docs/results/ as one archive per experiment.

The committed archives match their sha256 lists and runs.csv and hold no machine path; packing
is deterministic and leaves out what is not a run file; unpacking checks every member first
and refuses links, absolute names, `..` and files that differ; and the reports rebuild from an
unpacked archive with the committed numbers."""

import csv
import hashlib
import importlib.util
import io
import json
import lzma
import tarfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SPEC = importlib.util.spec_from_file_location(
    "results_archive", REPO / "benchmarks" / "results_archive.py"
)
archive = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(archive)

EVAL_HEADER = "env_steps,return_mean,return_std,episodes\r\n"


@pytest.fixture()
def results(tmp_path, monkeypatch) -> Path:
    """An empty docs/results/ of its own."""
    root = tmp_path / "results"
    root.mkdir()
    monkeypatch.setattr(archive, "RESULTS", root)
    return root


def write_run(folder: Path, arm: str, seed: int, returns: list[float]) -> None:
    folder.mkdir(parents=True)
    rows = "".join(f"{i * 1000},{r},0,5\r\n" for i, r in enumerate(returns))  # csv's CRLF
    (folder / "eval.csv").write_text(EVAL_HEADER + rows, newline="")
    info = {"task": "multigoal", "seed": seed, "arm": arm, "source": None}
    info["config"] = {"registry": "/work/exp3/checkpoints", "out": "/tmp/x/runs"}
    (folder / "run.json").write_text(json.dumps(info))
    (folder / "config.yaml").write_text("registry: /home/someone/runs/reg\ncwd: /work/exp3\n")


def make_experiment(results: Path) -> Path:
    experiment = results / "demo"
    write_run(experiment / "S_s0" / "runs" / "0", "scratch", 0, [1.0, 2.0, 3.0])
    write_run(experiment / "T_s0" / "runs" / "0", "a@v1", 0, [4.0, 6.0, 5.0])
    (experiment / "T_s0" / "runs" / "0" / "final_eval.json").write_text(
        json.dumps({"returns": [5.0, 7.0]})
    )
    write_run(experiment / "pretrain", "scratch", 3, [0.5])
    hidden = experiment / "S_s0" / "runs" / "0" / ".hydra"
    hidden.mkdir()
    (hidden / "config.yaml").write_text("x: 1\n")
    (experiment / "T_s0" / "runs" / "0" / "replay.safetensors").write_bytes(b"\0" * 64)
    (experiment / "report").mkdir()
    (experiment / "report" / "report.md").write_text("# kept in the tree\n")
    return experiment


def test_the_committed_archives_match_their_lists_and_tables():
    lines = archive.verify([])
    assert len(lines) >= 9 and all(line.endswith(": ok") for line in lines)
    for experiment in archive.experiments():
        folder = archive.RESULTS / experiment
        assert (folder / "README.md").is_file(), f"{experiment} has no README.md"
        tracked_raw = [p for p in folder.rglob("*") if p.name in archive.RAW_NAMES]
        assert [p for p in tracked_raw if not _ignored(p)] == []


def _ignored(path: Path) -> bool:
    """True when git ignores `path` (raw files unpacked beside the reports must not show)."""
    import subprocess

    probe = subprocess.run(["git", "check-ignore", "-q", str(path)], cwd=REPO)
    return probe.returncode == 0


def test_scrub_makes_machine_paths_relative():
    text = (
        '"/work/exp11/runs/quadruped_goal_wall/scratch/runs/0" cwd: /work/exp14\n'
        "hydra.run.dir=/tmp/rep_hw /home/me/x /Users/me/y /root/z"
    )
    assert archive.scrub(text) == (
        '"runs/quadruped_goal_wall/scratch/runs/0" cwd: .\nhydra.run.dir=tmp/rep_hw ~/x ~/y ~/z'
    )
    assert not archive.MACHINE_PATH.search(archive.scrub(text))
    kept = "runs/work/x https://example.com/home/x ~/a tmp/b"
    assert archive.scrub(kept) == kept


def test_scrub_rewrites_text_files_and_leaves_images_alone(tmp_path):
    """A report folder is scrubbed as a whole: its PNG is not text, so it is passed over."""
    (tmp_path / "report.md").write_text("hydra.run.dir=/work/runs/transfer/s100\n")
    image = b"\x89PNG\r\n\x1a\n\x00\xff"
    (tmp_path / "curves.png").write_bytes(image)
    assert archive.main(["scrub", str(tmp_path / "report.md"), str(tmp_path / "curves.png")]) == 0
    assert (tmp_path / "report.md").read_text() == "hydra.run.dir=transfer/s100\n"  # /work/CO/x: x
    assert (tmp_path / "curves.png").read_bytes() == image
    (tmp_path / "link.md").symlink_to(tmp_path / "report.md")
    assert archive.main(["scrub", str(tmp_path / "link.md")]) == 1


def test_pack_is_deterministic_and_takes_only_run_files(results):
    experiment = make_experiment(results)
    assert "3 runs" in archive.pack("demo", None, drop_missing=False)
    first = (experiment / archive.ARCHIVE).read_bytes()
    members = archive.read_archive(experiment)
    assert sorted(members) == [
        "S_s0/runs/0/config.yaml",
        "S_s0/runs/0/eval.csv",
        "S_s0/runs/0/run.json",
        "T_s0/runs/0/config.yaml",
        "T_s0/runs/0/eval.csv",
        "T_s0/runs/0/final_eval.json",
        "T_s0/runs/0/run.json",
        "pretrain/config.yaml",
        "pretrain/eval.csv",
        "pretrain/run.json",
    ]
    assert members["S_s0/runs/0/eval.csv"].startswith(EVAL_HEADER.encode())  # bytes as they were
    assert b"cwd: .\n" in members["pretrain/config.yaml"]
    assert not any(archive.MACHINE_PATH.search(data.decode()) for data in members.values())
    archive.pack("demo", None, drop_missing=False)
    assert (experiment / archive.ARCHIVE).read_bytes() == first
    with tarfile.open(experiment / archive.ARCHIVE, "r:xz") as tar:
        infos = tar.getmembers()
    assert {(i.mtime, i.uid, i.gid, i.uname, i.gname, i.mode) for i in infos} == {
        (0, 0, 0, "", "", 0o644)
    }
    with (experiment / archive.TABLE).open(newline="") as file:
        rows = {row["folder"]: row for row in csv.DictReader(file)}
    assert rows["T_s0/runs/0"]["arm"] == "a@v1" and rows["T_s0/runs/0"]["role"] == "transferred"
    assert rows["T_s0/runs/0"]["final_return"] == "5.00"
    assert rows["T_s0/runs/0"]["best_return"] == "6.00"
    assert rows["T_s0/runs/0"]["final_eval_return"] == "6.00"
    assert rows["S_s0/runs/0"]["arm"] == "scratch"
    assert rows["pretrain"]["arm"] == "pretrain multigoal"
    listing = (experiment / archive.SHA_LIST).read_text().splitlines()
    assert listing[0] == (
        hashlib.sha256(members["S_s0/runs/0/config.yaml"]).hexdigest() + "  S_s0/runs/0/config.yaml"
    )


def test_unpack_restores_the_files_and_refuses_to_overwrite_different_ones(results, tmp_path):
    make_experiment(results)
    archive.pack("demo", None, drop_missing=False)
    dest = tmp_path / "dest"
    assert "10 written" in archive.unpack("demo", dest, force=False)
    assert "0 written" in archive.unpack("demo", dest, force=False)  # the same files: nothing
    assert json.loads((dest / "T_s0/runs/0/run.json").read_text())["config"]["out"] == "tmp/x/runs"
    (dest / "pretrain" / "eval.csv").write_text("changed")
    with pytest.raises(archive.ArchiveError, match="differs"):
        archive.unpack("demo", dest, force=False)
    assert "1 written" in archive.unpack("demo", dest, force=True)


def test_unpack_refuses_a_link_in_the_way(results, tmp_path):
    make_experiment(results)
    archive.pack("demo", None, drop_missing=False)
    dest, elsewhere = tmp_path / "dest", tmp_path / "elsewhere"
    dest.mkdir()
    elsewhere.mkdir()
    (dest / "S_s0").symlink_to(elsewhere)
    with pytest.raises(archive.ArchiveError, match="a link in the way"):
        archive.unpack("demo", dest, force=False)
    assert list(elsewhere.iterdir()) == []


def test_pack_refuses_to_drop_archived_runs_that_are_not_on_disk(results, tmp_path):
    experiment = make_experiment(results)
    archive.pack("demo", None, drop_missing=False)
    source = tmp_path / "only_one"
    write_run(source / "S_s0" / "runs" / "0", "scratch", 0, [1.0])
    with pytest.raises(archive.ArchiveError, match="unpack it there first"):
        archive.pack("demo", source, drop_missing=False)
    archive.pack("demo", source, drop_missing=True)
    assert len(archive.read_archive(experiment)) == 3


def hostile(experiment: Path, entries: list[tuple[tarfile.TarInfo, bytes]], listed=None):
    """An archive of exactly `entries`, with a sha256 list of `listed` (default: all)."""
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w", format=tarfile.PAX_FORMAT) as tar:
        for info, data in entries:
            info.size = len(data) if info.isreg() else 0
            tar.addfile(info, io.BytesIO(data) if info.isreg() else None)
    experiment.mkdir(parents=True, exist_ok=True)
    (experiment / archive.ARCHIVE).write_bytes(lzma.compress(buffer.getvalue()))
    names = listed if listed is not None else [(i.name, d) for i, d in entries]
    (experiment / archive.SHA_LIST).write_text(
        "".join(f"{hashlib.sha256(d).hexdigest()}  {n}\n" for n, d in names)
    )


def entry(name: str, kind: bytes = tarfile.REGTYPE, link: str = "") -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.type, info.linkname = kind, link
    return info


@pytest.mark.parametrize(
    ("entries", "listed", "message"),
    [
        ([(entry("a/../../x.json"), b"{}")], [("ok.json", b"{}")], "with '..'"),
        ([(entry("/etc/x.json"), b"{}")], [("ok.json", b"{}")], "absolute"),
        ([(entry("run.json", tarfile.SYMTYPE, "/etc/passwd"), b"")], [], "not a regular file"),
        ([(entry("run.json", tarfile.LNKTYPE, "other"), b"")], [], "not a regular file"),
        ([(entry("d", tarfile.DIRTYPE), b"")], [], "not a regular file"),
        ([(entry("run.json"), b"{}")], [("run.json", b"[]")], "sha256 differs"),
        ([(entry("run.json"), b"{}")], [], "not in runs.sha256"),
        ([(entry("run.json"), b"{}")], [("run.json", b"{}"), ("eval.csv", b"")], "not in runs"),
        ([(entry("run.json"), b"{}"), (entry("run.json"), b"{}")], None, "listed twice"),
    ],
)
def test_unpack_refuses_hostile_archives_and_writes_nothing(
    results, tmp_path, entries, listed, message
):
    hostile(results / "bad", entries, listed)
    dest = tmp_path / "dest"
    with pytest.raises(archive.ArchiveError, match=message):
        archive.unpack("bad", dest, force=False)
    assert not dest.exists()


def test_the_learning_report_rebuilds_from_its_archive(tmp_path):
    """benchmarks/learning.py --report-only on the unpacked archive: every number of the
    committed summary.json comes back (the report has since added columns, not changed any)."""
    spec = importlib.util.spec_from_file_location("learning", REPO / "benchmarks/learning.py")
    learning = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(learning)
    archive.unpack("learning", tmp_path, force=False)
    learning.report(tmp_path)
    committed = json.loads((archive.RESULTS / "learning" / "summary.json").read_text())
    rebuilt = json.loads((tmp_path / "summary.json").read_text())
    assert len(rebuilt) == len(committed)
    for old, new in zip(committed, rebuilt):
        assert within(old, new), old["variant"]


def within(old, new) -> bool:
    """Every value of `old` is in `new`, the same (dicts may have gained keys)."""
    if isinstance(old, dict):
        return isinstance(new, dict) and all(k in new and within(v, new[k]) for k, v in old.items())
    return old == new


@pytest.mark.slow
def test_a_transfer_report_rebuilds_from_its_archive(tmp_path, monkeypatch):
    """quadruped_goal_wall's walk-away report, rebuilt with its committed command from the
    unpacked archive: the same threshold, jumpstart, final, IQM, time to threshold and
    P(improvement). AUC (and so the transfer ratio) has left the step-0 evaluation out since
    the report was made; the old rule, step 0 included, gives the committed per-seed AUCs."""
    import numpy as np

    from skilltransfer.cli import main

    archive.unpack("quadruped_goal_wall", tmp_path / "wall", force=False)
    monkeypatch.chdir(tmp_path / "wall")
    runs = ["scratch/runs", "walk_away_s0/runs", "walk_away_s1/runs", "walk_away_s2/runs"]
    out = tmp_path / "report"
    assert main(["compare-transfer", "--runs", *runs, f"out={out}", "allow_mixed=true"]) == 0
    committed = json.loads(
        (archive.RESULTS / "quadruped_goal_wall/report_walk_away/metrics.json").read_text()
    )
    rebuilt = json.loads((out / "metrics.json").read_text())
    assert rebuilt["threshold"] == committed["threshold"]
    assert rebuilt["eval_env_steps"] == committed["eval_env_steps"]
    for arm, old in committed["arms"].items():
        new = rebuilt["arms"][arm]
        for key in ("seeds", "source", "jumpstart", "iqm", "time_to_threshold"):
            assert new[key] == old[key], (arm, key)
        assert {k: new["final"][k] for k in old["final"]} == old["final"]
        if "probability_of_improvement" in old:
            assert new["probability_of_improvement"] == old["probability_of_improvement"]
        for seed, folder in enumerate(sorted(new["runs"])):
            rows = list(csv.DictReader((Path(folder) / "eval.csv").open()))
            steps = np.array([float(r["env_steps"]) for r in rows])
            returns = np.array([float(r["return_mean"]) for r in rows])
            auc = np.trapezoid(returns, steps) / (steps[-1] - steps[0])
            assert auc == pytest.approx(old["per_seed"]["auc"][seed], rel=1e-12)

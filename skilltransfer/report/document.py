"""Write a transfer report: metrics.json, curves.png, report.md, report.html and config copies.

`build_report` is the one path from run folders to a report. The live `compare-transfer` calls
it after training and `compare-transfer --runs DIR ...` calls it on finished runs, so both give
the same numbers by construction.

Layout of `out_dir`:

- `metrics.json`: strict JSON (no NaN/Infinity tokens): `inf` is written as the string "inf",
  an undefined value (`nan`) as null. It holds only what the runs and the bootstrap settings
  determine, so rebuilding from the same runs gives a byte-identical file.
- `curves.png`, `report.md` (links the PNG), `report.html` (self-contained: inline CSS, the PNG
  as a base64 data URI, no external references).
- `reproduce.json`: the caller's `extra` (commands, checkpoint references, settings) plus the
  command that rebuilds this report.
- `configs/<arm>/seed_<seed>/`: a copy of each run's `config.yaml` and `run.json` (its source
  checkpoint and provenance). The copies lack `eval.csv`, so a later search of `out_dir` for run
  folders does not pick them up.
"""

from __future__ import annotations

import base64
import re
import shlex
import shutil
from pathlib import Path
from typing import Any

from skilltransfer.report.comparison import compare
from skilltransfer.report.plots import plot_curves
from skilltransfer.report.render import dump_json, render_html, render_markdown
from skilltransfer.report.runs import (
    CONFIG_FILE,
    FINAL_EVAL_FILE,
    RUN_FILE,
    Run,
    check_one_revision,
    find_runs,
    group_by_arm,
)
from skilltransfer.report.sections import report_sections
from skilltransfer.safefile import write_atomic


def build_report(
    run_dirs: list[Path],
    out_dir: Path,
    threshold: float | None = None,
    extra: dict[str, Any] | None = None,
    reps: int = 2000,
    seed: int = 0,
    engine: str = "auto",
    allow_mixed: bool = False,
) -> dict[str, Path]:
    """Find the runs under `run_dirs`, compute the metrics and write the report into `out_dir`.

    Runs of more than one code revision, or of a modified tree, are refused unless
    `allow_mixed` (`runs.check_one_revision`); the report then says so in its summary.

    `extra` may carry `commands` (list of shell commands that produced the runs), `checkpoints`
    (reference -> detail, or a list of references), `rebuild` (the command that rebuilds this
    report; defaults to `skilltransfer compare-transfer --runs <run_dirs>`) and any other
    settings worth recording. Returns the written paths by name (see `write_report`).
    """
    runs = find_runs([Path(d) for d in run_dirs])
    code = check_one_revision(runs, allow_mixed)
    runs_by_arm = group_by_arm(runs)
    metrics = compare(runs_by_arm, threshold=threshold, reps=reps, seed=seed, engine=engine)
    metrics["code"] = code
    extra = dict(extra or {})
    extra.setdefault(
        "rebuild",
        shlex.join(["skilltransfer", "compare-transfer", "--runs", *map(str, run_dirs)]),
    )
    return write_report(Path(out_dir), metrics["task"], runs_by_arm, metrics, extra)


def write_report(
    out_dir: Path,
    task: str,
    runs_by_arm: dict[str, list[Run]],
    metrics: dict[str, Any],
    extra: dict[str, Any],
) -> dict[str, Path]:
    """Write every report file into `out_dir` and return their paths.

    Keys of the result: metrics, plot, markdown, html, reproduce, configs.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "metrics": out_dir / "metrics.json",
        "plot": out_dir / "curves.png",
        "markdown": out_dir / "report.md",
        "html": out_dir / "report.html",
        "reproduce": out_dir / "reproduce.json",
        "configs": out_dir / "configs",
    }
    write_atomic(paths["metrics"], dump_json(metrics).encode())
    write_atomic(paths["reproduce"], dump_json(extra).encode())
    threshold = metrics.get("threshold", {}).get("value")
    bootstrap = metrics.get("bootstrap", {})
    plot_curves(
        runs_by_arm,
        paths["plot"],
        title=f"{task}: fine-tuned from a checkpoint vs trained from scratch",
        threshold=threshold,
        reps=bootstrap.get("reps", 2000),
        seed=bootstrap.get("seed", 0),
    )
    copies = copy_configs(runs_by_arm, paths["configs"])
    sections = report_sections(task, runs_by_arm, metrics, extra, copies, out_dir)
    write_atomic(paths["markdown"], render_markdown(task, sections, image="curves.png").encode())
    image = base64.b64encode(paths["plot"].read_bytes()).decode("ascii")
    write_atomic(paths["html"], render_html(task, sections, image_base64=image).encode())
    return paths


def copy_configs(
    runs_by_arm: dict[str, list[Run]], configs_dir: Path
) -> dict[tuple[str, int], Path]:
    """Copy each run's config.yaml and run.json into `configs_dir/<arm>/seed_<seed>/`.

    The folder is emptied first so a rebuild with fewer runs leaves no stale copies.
    """
    if configs_dir.exists():
        shutil.rmtree(configs_dir)
    copies = {}
    for arm, runs in runs_by_arm.items():
        for run in runs:
            target = configs_dir / _safe_name(arm) / f"seed_{run.seed}"
            target.mkdir(parents=True)
            for name in (CONFIG_FILE, RUN_FILE, FINAL_EVAL_FILE):
                if (run.path / name).is_file():
                    shutil.copyfile(run.path / name, target / name)
            copies[(arm, run.seed)] = target
    return copies


def _safe_name(arm: str) -> str:
    """A folder name for an arm: references like "cheetah_run_any@v1" pass through unchanged."""
    return re.sub(r"[^A-Za-z0-9_.@=+-]", "_", arm)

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
import html
import json
import math
import re
import shlex
import shutil
from pathlib import Path
from typing import Any

from skilltransfer.report.metrics import compare
from skilltransfer.report.plots import arm_label, plot_curves
from skilltransfer.report.runs import (
    CONFIG_FILE,
    FINAL_EVAL_FILE,
    RUN_FILE,
    SCRATCH,
    Run,
    check_one_revision,
    find_runs,
    group_by_arm,
)

# (key in metrics.json, table label, kind of number, what it is)
METRICS: list[tuple[str, str, str, str]] = [
    ("jumpstart", "Jumpstart", "return", "mean across seeds of the first evaluation's return"),
    ("final", "Final", "return", "mean across seeds of the final return (see its basis above)"),
    (
        "auc",
        "AUC",
        "return",
        "mean across seeds of the area under the curve / step span, step-0 evaluation left out",
    ),
    ("iqm", "IQM final", "return", "interquartile mean of the final returns"),
    (
        "fine_tune_gain",
        "Fine-tune gain",
        "return",
        "AUC of the transferred arm minus AUC of the frozen skill (same source), paired by seed",
    ),
    (
        "time_to_threshold",
        "Time to threshold",
        "steps",
        "median across seeds of the env steps to first reach the threshold (linear between "
        "evaluations; never if half or more of the seeds never reach it)",
    ),
    (
        "transfer_ratio",
        "Transfer ratio",
        "ratio",
        "(AUC - AUC scratch) / |AUC scratch|, seed-mean AUCs",
    ),
    (
        "probability_of_improvement",
        "P(improvement)",
        "probability",
        "P(final > scratch final) + 0.5 P(equal) over pairs of seeds",
    ),
]

CSS = """
body { font-family: system-ui, sans-serif; max-width: 60rem; margin: 2rem auto; padding: 0 1rem;
       color: #222; line-height: 1.45; }
table { border-collapse: collapse; margin: 1rem 0; }
th, td { border: 1px solid #ccc; padding: 0.3rem 0.6rem; text-align: left; vertical-align: top; }
td { overflow-wrap: anywhere; }  /* long run-folder paths wrap instead of widening the page */
th { background: #f3f3f3; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
code, pre { background: #f6f6f6; padding: 0.1rem 0.3rem; }
pre { padding: 0.6rem; overflow-x: auto; }
img { max-width: 100%; }
.muted { color: #666; }
.warning { background: #fff4e5; border-left: 4px solid #e68a00; padding: 0.5rem 0.8rem; }
"""


# Fewer seeds than this per arm and the report says in words that its intervals are unreliable.
MIN_SEEDS = 5


def few_seeds_warning(metrics: dict[str, Any]) -> str | None:
    """The warning for a comparison with fewer than MIN_SEEDS seeds in some arm, else None."""
    counts = [len(entry["seeds"]) for entry in metrics["arms"].values()]
    fewest = min(counts) if counts else 0
    if fewest >= MIN_SEEDS:
        return None
    return (
        f"only {fewest} seed{'s' if fewest != 1 else ''} in the smallest arm (fewer than "
        f"{MIN_SEEDS}): the confidence intervals are unreliable. A bootstrap over so few seeds "
        "has only a handful of distinct resamples, so an interval can look certain when it is "
        "not (P(improvement) 1.00 [1.00, 1.00] then only says that every transferred seed beat "
        f"every scratch seed). Use seeds={MIN_SEEDS} or more before drawing conclusions."
    )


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
    paths["metrics"].write_text(dump_json(metrics))
    paths["reproduce"].write_text(dump_json(extra))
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
    sections = _sections(task, runs_by_arm, metrics, extra, copies, out_dir)
    paths["markdown"].write_text(render_markdown(task, sections, image="curves.png"))
    image = base64.b64encode(paths["plot"].read_bytes()).decode("ascii")
    paths["html"].write_text(render_html(task, sections, image_base64=image))
    return paths


def to_json(value: Any) -> Any:
    """Make `value` strict-JSON-safe: `inf` -> "inf", `-inf` -> "-inf", `nan` -> None,
    numpy scalars and arrays -> Python numbers and lists, paths -> strings."""
    if hasattr(value, "tolist"):  # numpy scalar or array
        value = value.tolist()
    if isinstance(value, float):
        if math.isnan(value):
            return None
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return value
    if isinstance(value, dict):
        return {str(key): to_json(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [to_json(item) for item in value]
    if isinstance(value, Path):
        return str(value)
    return value


def dump_json(value: Any) -> str:
    """Strict JSON text (fails rather than writes NaN), indented, keys in insertion order."""
    return json.dumps(to_json(value), indent=2, allow_nan=False) + "\n"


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


# ---------------------------------------------------------------------------------------------
# Rendering: one list of sections, written out as Markdown or as HTML.
# A section is (heading, blocks); a block is ("p", text), ("code", text), ("list", items),
# ("image", alt text) or ("table", (header, rows, numeric)), where numeric right-aligns the
# cells after the first column.


def format_value(value: Any, kind: str) -> str:
    """One number for the table: returns to 4 significant digits, steps with separators."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if value == "inf" or value == math.inf:
        return "never" if kind == "steps" else "inf"
    if value == "-inf" or value == -math.inf:
        return "-inf"
    if kind == "steps":
        return f"{value:,.0f}"
    if kind == "ratio":
        return f"{value:+.3f}"
    if kind == "probability":
        return f"{value:.2f}"
    return f"{value:.4g}"


def format_metric(metric: dict[str, Any] | None, kind: str) -> str:
    """`value [lo, hi]`, or an em dash where the metric does not apply (e.g. ratio of scratch)."""
    if metric is None:
        return "—"
    low, high = metric["ci"]
    value = format_value(metric["value"], kind)
    return f"{value} [{format_value(low, kind)}, {format_value(high, kind)}]"


def _sections(
    task: str,
    runs_by_arm: dict[str, list[Run]],
    metrics: dict[str, Any],
    extra: dict[str, Any],
    copies: dict[tuple[str, int], Path],
    out_dir: Path,
) -> list[tuple[str, list[tuple[str, Any]]]]:
    """The report's content, independent of the output format."""
    arms = metrics["arms"]
    bootstrap = metrics["bootstrap"]
    threshold = metrics["threshold"]
    header = [
        "Metric",
        *(f"{arm_label(arm)} ({arms[arm]['role']}, n={len(arms[arm]['seeds'])})" for arm in arms),
    ]
    rows = [
        [label, *(format_metric(arms[arm].get(key), kind) for arm in arms)]
        for key, label, kind, _ in METRICS
    ]
    rows[2:2] = [
        ["Final mean ± sd", *(_mean_sd(arms[arm]["final"]) for arm in arms)],
        ["Final median", *(format_value(arms[arm]["final"]["median"], "return") for arm in arms)],
    ]
    definitions = [f"{label}: {what}" for _, label, _, what in METRICS]
    definitions[2:2] = [
        "Final mean ± sd: sd is the sample standard deviation across seeds (ddof=1, n - 1)",
        "Final median: median across seeds of the final return",
    ]
    summary = (
        f"Task {task}. Threshold {format_value(threshold['value'], 'return')} "
        f"({threshold['rule']}). Values are point estimates with 95% confidence intervals from a "
        f"{bootstrap['method']}, {bootstrap['reps']} resamples, seed {bootstrap['seed']}, "
        f"engine: {bootstrap['engine']}. Curves are aligned on the scratch arm's evaluation "
        "steps (linear interpolation)."
    )

    run_rows = []
    for arm, runs in runs_by_arm.items():
        for run in runs:
            copy = copies[(arm, run.seed)].relative_to(out_dir)
            row = [arm, str(run.seed), run.source or "—", run.checkpoint or "—", str(run.path)]
            run_rows.append([*row, str(copy)])

    reproduce: list[tuple[str, Any]] = [("p", "Rebuild this report from the finished runs:")]
    reproduce.append(("code", str(extra.get("rebuild", ""))))
    if extra.get("commands"):
        reproduce.append(("p", "Commands that produced the runs:"))
        reproduce.append(("code", "\n".join(map(str, extra["commands"]))))
    checkpoints = _checkpoint_lines(arms, extra.get("checkpoints"))
    if checkpoints:
        reproduce.append(("p", "Checkpoint references:"))
        reproduce.append(("list", checkpoints))
    settings = {k: v for k, v in extra.items() if k not in ("rebuild", "commands", "checkpoints")}
    if settings:
        reproduce.append(("p", "Settings:"))
        reproduce.append(("code", dump_json(settings).rstrip()))
    reproduce.append(
        ("p", "Each run's config.yaml and run.json are copied under configs/; see reproduce.json.")
    )

    summary += f" Final return: {metrics['final_basis']}."
    warnings = [("warning", w) for w in (_code_warning(metrics), few_seeds_warning(metrics)) if w]
    notes = [("p", note) for note in reading_notes(metrics)]
    return [
        ("Summary", [*warnings, ("p", summary), *notes]),
        ("Metrics", [("table", (header, rows, True)), ("list", definitions)]),
        ("Comparisons", _comparison_blocks(metrics)),
        ("Curves", [("image", "IQM evaluation return per arm with 95% CI band")]),
        (
            "Runs",
            [
                (
                    "table",
                    (
                        ["Arm", "Seed", "Source", "Checkpoint", "Run folder", "Config copy"],
                        run_rows,
                        False,
                    ),
                )
            ],
        ),
        ("Reproduce", reproduce),
    ]


# A transferred arm whose first evaluation holds this share of its final return gained mostly
# what the skill brings before any update; a scratch AUC this small against the difference
# makes the transfer ratio (a quotient by it) swing with noise.
JUMPSTART_SHARE = 0.8
SMALL_BASELINE = 0.2


def reading_notes(metrics: dict[str, Any]) -> list[str]:
    """Plain-words guidance where the headline numbers mislead: a gain that is all jumpstart,
    or a transfer ratio over a near-zero scratch AUC."""
    arms = metrics["arms"]
    scratch = next((arm for arm in arms.values() if arm["role"] == "scratch"), None)
    notes = []
    for name, arm in arms.items():
        if arm["role"] != "transferred":
            continue
        start, end = arm["jumpstart"]["value"], arm["final"]["mean"]
        if end and end > 0 and start >= JUMPSTART_SHARE * end:
            notes.append(
                f"{arm_label(name)} starts at {format_value(start, 'return')} of its final "
                f"{format_value(end, 'return')}: most of its gain is what the skill earns before "
                "any update. The frozen arm and the fine-tune gain (transferred minus frozen) "
                "say what fine-tuning added."
            )
        if scratch is None:
            continue
        base, own = scratch["auc"]["value"], arm["auc"]["value"]
        if abs(base) < SMALL_BASELINE * abs(own - base):
            notes.append(
                f"The transfer ratio of {arm_label(name)} divides by scratch's AUC, "
                f"{format_value(base, 'return')}, near zero against the difference "
                f"{format_value(own - base, 'return')}: read the AUC difference in return units "
                "(Comparisons) rather than the ratio."
            )
    return notes


def _mean_sd(final: dict[str, Any]) -> str:
    sd = final["sd"]
    return f"{format_value(final['mean'], 'return')} ± {format_value(sd, 'return')}"


def _code_warning(metrics: dict[str, Any]) -> str | None:
    """The warning for a report that joins runs of several code states (allow_mixed=true)."""
    code = metrics.get("code") or {}
    if not code.get("mixed"):
        return None
    found = ", ".join(f"{state} ({count} runs)" for state, count in code["states"].items())
    return (
        f"allow_mixed=true: these runs come from more than one code revision or from a modified "
        f"tree ({found}); differences between arms may come from the code, not the transfer."
    )


def _comparison_blocks(metrics: dict[str, Any]) -> list[tuple[str, Any]]:
    """The comparisons table: each transferred arm against each baseline, with p-values."""
    found = metrics.get("comparisons") or []
    if not found:
        return [("p", "No transferred arm, so no comparisons.")]
    header = ["Comparison", "Metric", "Difference [95% CI]", "p", "p (Holm)", "n", "Test"]
    rows = [
        [
            f"{arm_label(c['a'])} - {arm_label(c['b'])}",
            c["metric"],
            format_metric({"value": c["difference"], "ci": c["ci"]}, "return"),
            _format_p(c["p"]),
            _format_p(c["p_holm"]),
            f"{c['n_a']} / {c['n_b']}" + (" paired" if c["paired"] else ""),
            c["test"],
        ]
        for c in found
    ]
    return [
        ("table", (header, rows, False)),
        ("p", str(metrics["comparison_rule"]) + "."),
    ]


def _format_p(p: Any) -> str:
    return "n/a" if p is None or (isinstance(p, float) and math.isnan(p)) else f"{p:.4g}"


def _checkpoint_lines(arms: dict[str, Any], given: Any) -> list[str]:
    """Source checkpoint of each transferred arm, then whatever the caller listed."""
    lines = [
        f"{entry['source'] or arm}: source checkpoint of arm {arm}"
        for arm, entry in arms.items()
        if arm != SCRATCH
    ]
    if isinstance(given, dict):
        lines += [f"{ref}: {detail}" for ref, detail in given.items()]
    elif isinstance(given, list | tuple):
        lines += [str(ref) for ref in given]
    return lines


def render_markdown(
    task: str, sections: list[tuple[str, list[tuple[str, Any]]]], image: str
) -> str:
    """The sections as GitHub-flavoured Markdown; the plot is linked as `image`."""
    out = [f"# Transfer report: {task}", ""]
    for heading, blocks in sections:
        out += [f"## {heading}", ""]
        for kind, content in blocks:
            if kind == "p":
                out += [content, ""]
            elif kind == "warning":
                out += [f"> **Warning:** {content}", ""]
            elif kind == "code":
                out += ["```", content, "```", ""]
            elif kind == "list":
                out += [f"- {item}" for item in content] + [""]
            elif kind == "image":
                out += [f"![{content}]({image})", ""]
            elif kind == "table":
                header, rows, _ = content
                out.append("| " + " | ".join(header) + " |")
                out.append("|" + "---|" * len(header))
                out += [
                    "| " + " | ".join(cell.replace("|", "\\|") for cell in r) + " |" for r in rows
                ]
                out.append("")
    return "\n".join(out)


def render_html(
    task: str, sections: list[tuple[str, list[tuple[str, Any]]]], image_base64: str
) -> str:
    """The sections as one self-contained HTML page: inline CSS, the PNG as a data URI."""
    esc = html.escape
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>Transfer report: {esc(task)}</title>",
        f"<style>{CSS}</style></head><body>",
        f"<h1>Transfer report: {esc(task)}</h1>",
    ]
    for heading, blocks in sections:
        out.append(f"<h2>{esc(heading)}</h2>")
        for kind, content in blocks:
            if kind == "p":
                out.append(f"<p>{esc(content)}</p>")
            elif kind == "warning":
                out.append(f'<p class="warning"><strong>Warning:</strong> {esc(content)}</p>')
            elif kind == "code":
                out.append(f"<pre><code>{esc(content)}</code></pre>")
            elif kind == "list":
                out.append("<ul>" + "".join(f"<li>{esc(i)}</li>" for i in content) + "</ul>")
            elif kind == "image":
                out.append(f'<img alt="{esc(content)}" src="data:image/png;base64,{image_base64}">')
            elif kind == "table":
                header, rows, numeric = content
                cell_tag = '<td class="num">' if numeric else "<td>"
                out.append("<table><thead><tr>")
                out += [f"<th>{esc(cell)}</th>" for cell in header]
                out.append("</tr></thead><tbody>")
                for row in rows:
                    first, *rest = row
                    cells = [f"<th>{esc(first)}</th>"] + [
                        f"{cell_tag}{esc(cell)}</td>" for cell in rest
                    ]
                    out.append("<tr>" + "".join(cells) + "</tr>")
                out.append("</tbody></table>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"

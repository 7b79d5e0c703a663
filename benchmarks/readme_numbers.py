"""README's demo numbers, written from what `make demo` produced: `make readme-numbers`.

    python benchmarks/readme_numbers.py [--demo runs/demo] [--readme README.md]

Reads the demo's evaluation (`<demo>/evaluate/summary.json`: episodes ending at each goal), its
transfer report (`<demo>/compare/metrics.json`: every arm's final return, the transfer ratio,
the paired comparisons) and its wall time (`<demo>/demo.log`, the "make demo took" line that
`make readme-numbers` keeps), and rewrites the block between README's readme-numbers markers.
So README's numbers are those of the last `make demo` run this way, never typed by hand.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
BEGIN, END = "<!-- readme-numbers:begin -->", "<!-- readme-numbers:end -->"


def revision() -> str:
    done = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO
    )
    return done.stdout.strip() or "unknown"


def fmt(value: float | None, digits: int = 1) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def block(demo: Path) -> str:
    evaluation = json.loads((demo / "evaluate" / "summary.json").read_text())
    metrics = json.loads((demo / "compare" / "metrics.json").read_text())
    log = (demo / "demo.log").read_text() if (demo / "demo.log").exists() else ""
    took = re.search(r"make demo took (\d+ min \d+ s)", log)
    counts = evaluation["goal_counts"]
    episodes = len(evaluation["returns"])
    arms = metrics["arms"]
    by_role = {arm["role"]: (name, arm) for name, arm in arms.items()}
    _, scratch = by_role["scratch"]
    transferred_name, transferred = by_role["transferred"]
    ratio = transferred.get("transfer_ratio", {})
    seeds = len(transferred["seeds"])
    finals = [
        f"{role} {fmt(arm['final']['mean'])} +- {fmt(arm['final']['sd'])}"
        for role, (_, arm) in sorted(by_role.items())
    ]
    against_scratch = next(
        (
            c
            for c in metrics.get("comparisons", [])
            if c["a"] == transferred_name and c["b"] == "scratch" and c["metric"] == "final"
        ),
        None,
    )
    ran = f", which ran `make demo` in {took.group(1)} of wall clock" if took else ""
    lines = [
        f"From `make readme-numbers` at {revision()}{ran}:",
        f"the multigoal skill ends at a goal in {evaluation['at_goal']} of {episodes} stochastic "
        f"episodes ({' / '.join(str(n) for n in counts.values())} at "
        f"{' / '.join(counts)}). Fine-tuned on `multigoal_single` (only (5, 0) pays) for "
        f"{int(metrics['eval_env_steps'][-1]):,} steps at {seeds} seeds per arm, the final returns "
        f"(mean +- sample sd) are {', '.join(finals)}; transfer ratio "
        f"{fmt(ratio.get('value'), 2)} [{fmt((ratio.get('ci') or [None])[0], 2)}, "
        f"{fmt((ratio.get('ci') or [None, None])[1], 2)}]"
        + (
            f", transferred minus scratch {fmt(against_scratch['difference'])} "
            f"(Holm-corrected p = {fmt(against_scratch['p_holm'], 3)})"
            if against_scratch
            else ""
        )
        + f". With {seeds} seeds the report warns that its intervals are unreliable "
        f"(scratch's final: {fmt(scratch['final']['mean'])}).",
    ]
    return "\n".join([BEGIN, *textwrap.wrap(" ".join(lines), 96, break_on_hyphens=False), END])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demo", type=Path, default=REPO / "runs" / "demo")
    parser.add_argument("--readme", type=Path, default=REPO / "README.md")
    args = parser.parse_args()
    text = args.readme.read_text()
    if BEGIN not in text or END not in text:
        print(f"readme-numbers: {args.readme} lacks the markers {BEGIN} ... {END}", file=sys.stderr)
        return 2
    start, end = text.index(BEGIN), text.index(END) + len(END)
    new = text[:start] + block(args.demo) + text[end:]
    args.readme.write_text(new)
    print(f"readme-numbers: {args.readme} updated from {args.demo}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

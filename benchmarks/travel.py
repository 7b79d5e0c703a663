"""How far and in which directions a quadruped skill travels: the travel skill's milestones.

    python benchmarks/travel.py SUMMARY.json [SUMMARY.json ...] [--out OUT.json]

Each SUMMARY.json is what `skilltransfer evaluate` writes for a quadruped task: per episode
its `final_positions`, `displacements`, `path_lengths` and `returns`. It prints, per file, the
distance from the start after the episode (mean, min, max), the path length, the return, and
the spread of the end directions: the mean resultant length of the unit vectors from the start
to each end (0: directions spread evenly around the circle, 1: all one way) and
the count of ends per quadrant of the plane (+x+y, -x+y, -x-y, +x-y). The travel criterion of
docs/results/quadruped_travel/plan.md is checked on each file: mean distance >= 8 m and every
quadrant holding at least 2 ends. On the summaries of benchmarks/travel_headings.py (evenly
spread start headings, `distance_by_start_quadrant`) it also checks the fifth plan's amended
rule: mean >= 8 m, >= 3 ends per quadrant and >= 8 m from every quadrant of start headings.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

CRITERION_M = 8.0
MIN_PER_QUADRANT = 2
SPREAD_MIN_PER_QUADRANT = 3  # the amended rule, on 24 evenly spread starts


def travel(summary: dict) -> dict:
    """The travel figures of one evaluate summary."""
    ends = np.asarray(summary["final_positions"], dtype=float)
    distances = np.asarray(summary["displacements"], dtype=float)
    angles = np.arctan2(ends[:, 1], ends[:, 0])
    resultant = float(np.hypot(np.cos(angles).mean(), np.sin(angles).mean()))
    quadrant = ((angles % (2 * np.pi)) // (np.pi / 2)).astype(int)
    per_quadrant = np.bincount(quadrant, minlength=4).tolist()
    row = {
        "episodes": len(distances),
        "return_mean": float(np.mean(summary["returns"])),
        "distance_mean": float(distances.mean()),
        "distance_min": float(distances.min()),
        "distance_max": float(distances.max()),
        "path_length_mean": float(np.mean(summary["path_lengths"])),
        "direction_resultant": resultant,
        "ends_per_quadrant": per_quadrant,
        "criterion_met": bool(
            distances.mean() >= CRITERION_M and min(per_quadrant) >= MIN_PER_QUADRANT
        ),
    }
    if "distance_by_start_quadrant" in summary:
        row["spread_rule_met"] = bool(
            distances.mean() >= CRITERION_M
            and min(per_quadrant) >= SPREAD_MIN_PER_QUADRANT
            and min(summary["distance_by_start_quadrant"]) >= CRITERION_M
        )
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("summaries", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, help="write the figures as JSON here")
    args = parser.parse_args(argv)
    results = {}
    for path in args.summaries:
        row = travel(json.loads(path.read_text()))
        results[str(path)] = row
        print(
            f"{path}: {row['distance_mean']:.2f} m from the start ({row['distance_min']:.2f}-"
            f"{row['distance_max']:.2f}), path {row['path_length_mean']:.1f} m, return "
            f"{row['return_mean']:.0f}; directions: resultant {row['direction_resultant']:.2f}, "
            f"per quadrant {row['ends_per_quadrant']}; criterion "
            f"{'met' if row['criterion_met'] else 'not met'}"
            + (
                f"; amended rule {'met' if row['spread_rule_met'] else 'not met'}"
                if "spread_rule_met" in row
                else ""
            )
        )
    if args.out:
        args.out.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Transfer reports: read finished runs, compute metrics with bootstrap CIs, write the report.

`build_report(run_dirs, out_dir)` is the entry point; the modules, in the order data flows:
`runs` (run folders -> curves), `metrics` (curves -> numbers), `plots` (curves.png) and
`document` (metrics.json, report.md, report.html).
"""

from skilltransfer.report.document import build_report, few_seeds_warning, write_report
from skilltransfer.report.metrics import compare
from skilltransfer.report.plots import plot_curves
from skilltransfer.report.runs import Run, find_runs, group_by_arm, load_run

__all__ = [
    "Run",
    "build_report",
    "compare",
    "few_seeds_warning",
    "find_runs",
    "group_by_arm",
    "load_run",
    "plot_curves",
    "write_report",
]

"""curves.png: evaluation return against env steps, one line per arm, with a 95% CI band.

Each line is the IQM across seeds at every evaluation (on the scratch grid, see
`runs.align_curves`), the band its stratified-bootstrap 95% interval (`bootstrap.iqm_band`).
The figure is drawn with matplotlib's object API on an Agg canvas, so no display and no global
pyplot state are involved.
"""

from __future__ import annotations

import io
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import EngFormatter

from skilltransfer.report.bootstrap import iqm_band
from skilltransfer.report.runs import FROZEN_PREFIX, SCRATCH, Run, align_curves
from skilltransfer.safefile import write_atomic

SCRATCH_COLOR = "#555555"  # the baseline in neutral grey, so the transferred arms stand out
ARM_COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b"]


def arm_label(arm: str) -> str:
    """An arm in words: 'trained from scratch', 'NAME@vN frozen (no updates)' or
    'fine-tuned from NAME@vN'."""
    if arm == SCRATCH:
        return "trained from scratch"
    if arm.startswith(FROZEN_PREFIX):
        return f"{arm.removeprefix(FROZEN_PREFIX)} frozen (no updates)"
    return f"fine-tuned from {arm}"


def plot_curves(
    runs_by_arm: dict[str, list[Run]],
    path: Path,
    title: str,
    threshold: float | None = None,
    reps: int = 2000,
    seed: int = 0,
) -> Path:
    """Draw the IQM curve and its 95% band for every arm into `path` (PNG); return `path`.

    `threshold`, when given, is drawn as a dashed horizontal line (the time-to-threshold level).
    """
    grid, curves = align_curves(runs_by_arm)
    figure = Figure(figsize=(8, 4.8), dpi=120, layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    others = iter(ARM_COLORS)
    for arm, curve in curves.items():
        color = SCRATCH_COLOR if arm == SCRATCH else next(others, None)
        center, low, high = iqm_band(curve, reps=reps, seed=seed)
        label = arm_label(arm) + f" (n={curve.shape[0]} seeds)"
        (line,) = axes.plot(grid, center, color=color, linewidth=2, label=label)
        axes.fill_between(grid, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
    if threshold is not None:
        axes.axhline(
            threshold,
            color="black",
            linestyle="--",
            linewidth=1,
            label=f"threshold {threshold:.4g}",
        )
    axes.xaxis.set_major_formatter(EngFormatter())  # 200 k, 1 M: no offset text to decode
    axes.set_xlabel("env steps")
    axes.set_ylabel("evaluation return (IQM across seeds)")
    axes.set_title(title)
    axes.grid(alpha=0.3)
    axes.legend(loc="best", frameon=False)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # No "Software" tag: the PNG bytes then depend only on the data, not the matplotlib version.
    image = io.BytesIO()
    figure.savefig(image, format="png", metadata={"Software": None})
    write_atomic(path, image.getvalue())
    return path

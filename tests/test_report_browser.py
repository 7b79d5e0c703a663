"""report.html in a real headless browser: the page renders and its figure shows."""

import numpy as np
import pytest
from PIL import Image
from test_report import write_comparison  # noqa: I001  (the synthetic runs of test_report)

from skilltransfer.report import build_report
from skilltransfer.report.browser import find_browser, screenshot
from skilltransfer.report.plots import ARM_COLORS, SCRATCH_COLOR


def pixels_near(image: np.ndarray, hex_color: str, tolerance: int = 30) -> int:
    rgb = np.array([int(hex_color[i : i + 2], 16) for i in (1, 3, 5)])
    return int((np.abs(image[..., :3].astype(int) - rgb).max(axis=-1) < tolerance).sum())


@pytest.mark.slow
def test_report_page_and_figure_show_in_chromium(tmp_path):
    if find_browser() is None:
        pytest.skip("no Chromium (apt-get install chromium)")
    paths = build_report([write_comparison(tmp_path / "runs", seeds=3)], tmp_path / "report")
    shot = np.asarray(Image.open(screenshot(paths["html"], tmp_path / "shot.png")))
    assert shot.shape[:2] == (1900, 1100)
    top = shot[:120]
    assert (top[..., :3] < 80).all(axis=-1).sum() > 500  # the heading's dark text
    # the figure decoded and drew both arms: the transferred arm's blue, scratch's grey
    assert pixels_near(shot, ARM_COLORS[0]) > 1000
    assert pixels_near(shot, SCRATCH_COLOR, tolerance=8) > 1000
    assert pixels_near(shot, "#fff4e5", tolerance=3) > 10_000  # the few-seeds warning box

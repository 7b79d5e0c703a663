"""Render a report page in headless Chromium: what a reader's browser shows, as a PNG.

    python -m skilltransfer.report.browser runs/demo/compare/report.html docs/img/report.png

Used by `make report-screenshot` and by the slow test that checks the page and its figure
appear. Needs Chromium (Debian: `apt-get install chromium`); nothing is fetched over the network
(the report is self-contained).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from skilltransfer.errors import UserError

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_browser() -> str | None:
    """The path of an installed Chromium-family browser, or None."""
    return next((path for name in BROWSERS if (path := shutil.which(name))), None)


def screenshot(page: Path, out: Path, width: int = 1100, height: int = 1900) -> Path:
    """Load `page` in headless Chromium and write a `width` x `height` screenshot to `out`."""
    browser = find_browser()
    if browser is None:
        raise UserError("no Chromium found; install it (Debian: apt-get install chromium)")
    page, out = Path(page).resolve(), Path(out).resolve()
    if not page.is_file():
        raise UserError(f"no such page: {page}")
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as profile:  # a throwaway profile: no user state
        command = [
            browser,
            "--headless",
            "--no-sandbox",  # containers run as root, where Chromium's sandbox cannot start
            "--disable-gpu",
            "--hide-scrollbars",
            f"--user-data-dir={profile}",
            f"--window-size={width},{height}",
            f"--screenshot={out}",
            page.as_uri(),
        ]
        done = subprocess.run(command, capture_output=True, text=True, timeout=120)
    if done.returncode != 0 or not out.is_file():
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise UserError(f"{Path(browser).name} could not render {page}: {last}")
    return out


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python -m skilltransfer.report.browser PAGE.html OUT.png", file=sys.stderr)
        return 2
    try:
        print(f"wrote {screenshot(Path(argv[0]), Path(argv[1]))}")
    except UserError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

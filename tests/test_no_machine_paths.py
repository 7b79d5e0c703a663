"""What a user's clone carries in checkpoints/ and conf/ holds no path of the machine it came
from (the registry fills a checkpoint's `path` in on load; the shipped skills' run folders are
not shipped)."""

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
MACHINE_PATH = re.compile(r"(?<![\w.])/(?:work|tmp|home|root|Users)/")


def test_shipped_checkpoints_and_configs_hold_no_absolute_machine_path():
    listed = subprocess.run(
        ["git", "ls-files", "checkpoints", "conf"], capture_output=True, text=True, cwd=REPO
    ).stdout.split()
    texts = [f for f in listed if f.endswith((".json", ".yaml", ".yml", ".md"))]
    assert texts, "git ls-files found nothing to check"
    found = [f for f in texts if MACHINE_PATH.search((REPO / f).read_text(errors="replace"))]
    assert found == []


def test_no_raw_hydra_run_folders_are_tracked():
    listed = subprocess.run(["git", "ls-files"], capture_output=True, text=True, cwd=REPO)
    assert [f for f in listed.stdout.split() if "/.hydra/" in f] == []

"""`make gpu-check` works before a GPU is lent: the same script on the CPU, small budgets."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parent.parent
SPEC = importlib.util.spec_from_file_location("gpu_check", REPO / "benchmarks" / "gpu_check.py")
gpu_check = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(gpu_check)


def test_tolerance_used_is_the_equivalence_tests_bound():
    b = torch.tensor([1.0, 0.0])
    assert gpu_check.tolerance_used(b, b) == 0.0
    assert gpu_check.tolerance_used(b + torch.tensor([0.0, 1e-5]), b) == pytest.approx(1.0)
    assert gpu_check.tolerance_used(b * (1 + 3e-4), b) > 1  # 3x rtol: beyond it


def test_both_implementations_agree_on_the_cpu_at_the_cheetah_defaults():
    torch.set_num_threads(1)
    result = gpu_check.agreement(torch.device("cpu"), updates=6)
    assert result["equal"] and result["parameter_tolerance_used"] < 0.1


@pytest.mark.slow
def test_gpu_check_runs_on_the_cpu_and_writes_its_results(tmp_path):
    out = REPO / "benchmarks" / "results" / "gpu_check_cpu.json"
    before = out.read_bytes() if out.exists() else None
    try:
        done = subprocess.run(
            [sys.executable, str(REPO / "benchmarks" / "gpu_check.py"), "--device", "cpu",
             "--steps", "1100", "--updates", "5", "--no-doc"],
            capture_output=True, text=True, timeout=600, cwd=REPO,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
        result = json.loads(out.read_text())
        assert result["agreement"]["equal"] and result["training"]["agent_impl"] == "fast"
        assert result["training"]["steps_per_s"] > 0 and 0 < result["update_share"] <= 1
    finally:  # the committed CPU figure stays as it was
        if before is not None:
            out.write_bytes(before)
        else:
            out.unlink(missing_ok=True)

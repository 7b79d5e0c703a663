"""The GPU check: `make gpu-check` (about 3 minutes on one H100; also runs on the CPU).

    .venv/bin/python benchmarks/gpu_check.py [--device auto|cuda|cpu] [--steps N] [--no-doc]

Three measurements on `--device` (auto: CUDA when available), written to
benchmarks/results/gpu_check_<device>.json and, unless --no-doc, to docs/performance.md
between its gpu-check markers:

1. **The two implementations agree on the device**: the reference agent (autograd) and the
   fast path (hand-written gradients) from one seed, at the cheetah family's defaults on
   cheetah_run's sizes, through the same `--updates` batches: how much of the CPU equivalence
   test's tolerance (rtol 1e-4, atol 1e-5) the losses and the final parameters use.
2. **Training**: `skilltransfer pretrain task=cheetah_run device=D` at its defaults, timed as
   a whole process at two budgets (`--steps` and twice that), steps/s = the difference in
   steps over the difference in wall time (start-up and the final save cancel), updates from
   1000 transitions as in benchmarks/run.py's e2e figure. `agent.impl=auto` picks the
   reference on CUDA.
3. **The update's share of a training step**: `agent.update` alone at the same settings on
   random batches (CUDA synchronised before the clock is read), times the training steps/s.

Exits non-zero if the implementations disagree or a training run fails.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parent.parent
DOC = REPO / "docs" / "performance.md"
BEGIN, END = "<!-- gpu-check:begin -->", "<!-- gpu-check:end -->"
OBS, ACT = 17, 6  # cheetah_run
RTOL, ATOL = 1e-4, 1e-5  # tests/test_agent_equivalence.py's bounds


def cheetah_config(impl: str):
    from skilltransfer.agent.config import SQLConfig
    from skilltransfer.config import load_config

    cfg, _ = load_config("pretrain", ["task=cheetah_run"])
    agent = {key: cfg.agent[key] for key in cfg.agent}
    return SQLConfig.from_dict({**agent, "impl": impl, "hidden": list(agent["hidden"])})


def random_batches(n: int, size: int, device: torch.device) -> list[dict[str, torch.Tensor]]:
    g = torch.Generator().manual_seed(0)
    batches = []
    for _ in range(n):
        batch = {
            "obs": torch.randn(size, OBS, generator=g),
            "action": torch.rand(size, ACT, generator=g) * 2 - 1,
            "reward": torch.rand(size, generator=g),
            "next_obs": torch.randn(size, OBS, generator=g),
            "discount": (torch.rand(size, generator=g) > 0.01).float(),
        }
        batches.append({key: value.to(device) for key, value in batch.items()})
    return batches


def tolerance_used(a: torch.Tensor, b: torch.Tensor) -> float:
    """max |a - b| / (ATOL + RTOL |b|): at most 1 where the CPU equivalence test's
    `assert_close(rtol=1e-4, atol=1e-5)` passes."""
    a, b = a.double().cpu(), b.double().cpu()
    return float(((a - b).abs() / (ATOL + RTOL * b.abs())).max()) if a.numel() else 0.0


def agreement(device: torch.device, updates: int) -> dict:
    """Reference against fast on `device`: the share of the equivalence test's tolerance that
    the losses and the final parameters use (<= 1: equal)."""
    from skilltransfer.agent.fast.agent import FastSQLAgent
    from skilltransfer.agent.sql import SQLAgent

    reference = SQLAgent(OBS, ACT, cheetah_config("reference"), seed=1, device=device)
    fast = FastSQLAgent(OBS, ACT, cheetah_config("fast"), seed=1, device=device)
    loss_gap = 0.0
    for batch in random_batches(updates, reference.config.batch_size, device):
        ours, theirs = reference.update(batch), fast.update(batch)
        loss_gap = max(loss_gap, *(tolerance_used(ours[k], theirs[k]) for k in ours))
    tensors_r, _ = reference.state()
    tensors_f, _ = fast.state()
    parameter_gap = max(
        tolerance_used(tensors_r[key], tensors_f[key])
        for key in tensors_r
        if key != "generator" and tensors_r[key].is_floating_point()
    )
    return {
        "updates": updates,
        "loss_tolerance_used": loss_gap,
        "parameter_tolerance_used": parameter_gap,
        "rtol": RTOL,
        "atol": ATOL,
        "equal": loss_gap <= 1 and parameter_gap <= 1,
    }


def training_rate(device: str, steps: int, threads: int) -> dict:
    """Whole-process wall time of `pretrain task=cheetah_run` at `steps` and `2 * steps`."""
    walls = {}
    with tempfile.TemporaryDirectory() as scratch:
        for n in (steps, 2 * steps):
            command = [
                sys.executable, "-m", "skilltransfer.cli", "pretrain", "task=cheetah_run",
                f"device={device}", f"steps={n}", f"threads={threads}", "train.min_replay=1000",
                "rollouts.eval=false", "eval.interval=100000000", "eval.episodes=1",
                f"name=gpu-check-{n}", f"registry={scratch}/registry",
                f"hydra.run.dir={scratch}/run{n}",
            ]  # fmt: skip
            start = time.perf_counter()
            done = subprocess.run(command, capture_output=True, text=True, cwd=REPO)
            walls[n] = time.perf_counter() - start
            if done.returncode:
                raise SystemExit(f"gpu-check: pretrain failed: {done.stderr.strip()[-500:]}")
            impl = re.search(r"agent: (\w+) implementation", done.stdout + done.stderr)
    return {
        "budgets": [steps, 2 * steps],
        "wall_s": [round(walls[steps], 2), round(walls[2 * steps], 2)],
        "steps_per_s": steps / (walls[2 * steps] - walls[steps]),
        "agent_impl": impl.group(1) if impl else None,
    }


def update_time(device: torch.device, updates: int) -> float:
    """Seconds per `agent.update` at the cheetah defaults (auto's implementation)."""
    from skilltransfer.agent import make_agent

    agent = make_agent(OBS, ACT, cheetah_config("auto"), seed=0, device=device)
    batches = random_batches(16, agent.config.batch_size, device)
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    for batch in batches[:8]:  # warm-up: kernels, allocator
        agent.update(batch)
    sync()
    start = time.perf_counter()
    for i in range(updates):
        agent.update(batches[i % len(batches)])
    sync()
    return (time.perf_counter() - start) / updates


def device_name(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    return f"CPU ({os.cpu_count()} cores)"


def write_doc(result: dict) -> None:
    text = DOC.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"gpu-check: {DOC} lacks the markers {BEGIN} ... {END}")
    agree, train = result["agreement"], result["training"]
    block = "\n".join([
        BEGIN,
        f"`make gpu-check` on {result['device_name']} ({result['date']}; torch "
        f"{result['torch']}): `python benchmarks/gpu_check.py --device {result['device']}`.",
        "",
        "| figure | value |",
        "| --- | ---: |",
        f"| reference vs fast, {agree['updates']} updates: share of the equivalence test's "
        f"tolerance (rtol {RTOL:g}, atol {ATOL:g}) used by the losses / the parameters | "
        f"{agree['loss_tolerance_used']:.2f} / {agree['parameter_tolerance_used']:.2f} |",
        f"| `pretrain task=cheetah_run` ({train['agent_impl']}), train steps/s "
        f"{train['budgets'][0]}->{train['budgets'][1]} | {train['steps_per_s']:.1f} |",
        f"| `agent.update` alone, ms | {1e3 * result['update_s']:.2f} |",
        f"| the update's share of a training step | {result['update_share']:.2f} |",
        END,
    ])  # fmt: skip
    start, end = text.index(BEGIN), text.index(END) + len(END)
    DOC.write_text(text[:start] + block + text[end:])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="auto", help="auto | cuda | cuda:N | cpu")
    parser.add_argument("--steps", type=int, default=None, help="default: 3000 CUDA, 1500 CPU")
    parser.add_argument("--updates", type=int, default=None, help="default: 200 CUDA, 30 CPU")
    parser.add_argument("--threads", type=int, default=1, help="torch threads of the runs")
    parser.add_argument("--no-doc", action="store_true", help="leave docs/performance.md alone")
    args = parser.parse_args()
    name = "cuda" if args.device == "auto" and torch.cuda.is_available() else args.device
    name = "cpu" if name == "auto" else name
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise SystemExit("gpu-check: --device cuda but torch sees no CUDA device")
    device = torch.device(name)
    on_gpu = device.type == "cuda"
    steps = args.steps or (3000 if on_gpu else 1500)
    updates = args.updates or (200 if on_gpu else 30)
    torch.set_num_threads(args.threads)

    print(f"gpu-check on {device_name(device)}: implementations ...", flush=True)
    agree = agreement(device, updates)
    print(f"  {json.dumps(agree)}\ngpu-check: training ...", flush=True)
    train = training_rate(name, steps, args.threads)
    print(f"  {json.dumps(train)}\ngpu-check: the update alone ...", flush=True)
    update_s = update_time(device, updates)
    result = {
        "device": name,
        "device_name": device_name(device),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "torch": torch.__version__,
        "agreement": agree,
        "training": train,
        "update_s": update_s,
        "update_share": min(1.0, update_s * train["steps_per_s"]),
    }
    out = REPO / "benchmarks" / "results" / f"gpu_check_{device.type}.json"
    out.write_text(json.dumps(result, indent=2) + "\n")
    if not args.no_doc:
        write_doc(result)
    print(f"gpu-check: {out.relative_to(REPO)}; update share {result['update_share']:.2f}")
    if not agree["equal"]:
        print("gpu-check: the implementations disagree beyond the bound", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

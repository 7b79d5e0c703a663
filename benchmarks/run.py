"""The performance harness: skilltransfer against Stable-Baselines3 SAC, in one run on one machine.

    make bench                        # installs the `bench` extra, then runs this
    .venv/bin/python benchmarks/run.py [--quick] [--only env,update,e2e,multigoal]
                                       [--reps 3] [--no-doc]

Sections (each measured in fresh child processes, each figure the median of `--reps` or more):

1. env: raw dm_control steps/s with random actions (cheetah_run, walker_walk, quadruped_run)
   and skilltransfer's collection loop (act + env step + flatten + buffer insert);
2. update: SQL updates/s at the default sizes, 1 and 2 torch threads, with their FLOP rate as a
   fraction of the same matrix products timed alone (`update_rate.py`, `flops.py`);
3. e2e: training steps/s of `skilltransfer pretrain task=cheetah_run` at defaults and of SB3 SAC
   on cheetah_run through shimmy, at SB3's defaults and at our width and batch, each as
   (N2 - N1) / (t2 - t1) over two budgets so start-up and warm-up cancel; first updates at
   1000 transitions for all (our `train.min_replay`, SB3's `learning_starts`);
4. multigoal: wall time of the default `skilltransfer pretrain task=multigoal` (all four goals).

Before each measurement the harness waits (60 s at a time, a few times) while other processes
keep the CPU busy, and records the 1-minute load average and the cores others used before and
during it (`common.py`). Results go to benchmarks/results/latest.json and, as a table, to
stdout and to docs/performance.md (between its `bench:table` markers) unless --no-doc.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import signal
import statistics
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import PYTHON, REPO, machine, run_json, run_timed, wait_for_quiet  # noqa: E402

TASKS = ["cheetah_run", "walker_walk", "quadruped_run"]
SKILLTRANSFER = str(Path(PYTHON).with_name("skilltransfer"))
BEGIN, END = "<!-- bench:table:begin -->", "<!-- bench:table:end -->"


class Harness:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.first = True
        self.scratch = Path(tempfile.mkdtemp(prefix="skilltransfer-bench-"))

    def quiet(self) -> dict:
        """Wait for a quiet machine; the load average is gated on only before our first run."""
        a = self.args
        state = wait_for_quiet(a.max_load, a.max_others, a.waits, check_load=self.first)
        self.first = False
        return state

    # Sections ----------------------------------------------------------------------------
    def env(self) -> dict:
        steps, repeats = (500, 3) if self.args.quick else (3000, max(5, self.args.reps))
        state = self.quiet()
        result = run_json(
            [
                PYTHON,
                "benchmarks/env_rates.py",
                *TASKS,
                "--steps",
                str(steps),
                "--repeats",
                str(repeats),
            ]  # fmt: skip
        )
        return {**state, **result}

    def update(self) -> dict:
        """1 and 2 threads on the default (oneDNN) CPU layers, and 2 on plain PyTorch ops."""
        updates, repeats = (30, 3) if self.args.quick else (200, max(5, self.args.reps))
        out = {}
        for threads, library in ((1, None), (2, None), (2, "blas")):
            state = self.quiet()
            extra = ["--cpu-matmul", library] if library else []
            result = run_json(
                [
                    PYTHON,
                    "benchmarks/update_rate.py",
                    "--threads",
                    str(threads),
                    "--updates",
                    str(updates),
                    "--repeats",
                    str(repeats),
                    *extra,
                ]  # fmt: skip
            )
            out[f"threads_{threads}" + (f"_{library}" if library else "")] = {**state, **result}
        return out

    def e2e(self) -> dict:
        """Steps/s from two budgets, systems interleaved within each repetition."""
        n1, n2 = (1100, 1300) if self.args.quick else (self.args.n1, self.args.n2)
        reps = 1 if self.args.quick else self.args.reps
        # SB3 gets every core; ours runs at its default `threads: 0`, the cores free at start-up
        # (all of them here: the harness waits for a quiet machine before each measurement).
        threads = str(os.cpu_count() or 1)
        sac = [PYTHON, "benchmarks/sb3_sac.py", "--threads", threads, "--learning-starts", "1000"]
        systems = {
            "skilltransfer": lambda n, tag: self._pretrain(
                tag,
                "task=cheetah_run",
                f"steps={n}",
                "train.min_replay=1000",
                "rollouts.eval=false",
                "eval.interval=100000000",
                "eval.episodes=1",
            ),  # fmt: skip
            "sb3_sac_default": lambda n, tag: [*sac, "--steps", str(n)],
            "sb3_sac_128x128_batch128": lambda n, tag: [
                *sac,
                "--steps",
                str(n),
                "--net",
                "128",
                "128",
                "--batch",
                "128",
            ],  # fmt: skip
        }
        if self.args.threads1:
            systems["skilltransfer_threads1"] = lambda n, tag: [
                *systems["skilltransfer"](n, tag),
                "threads=1",
            ]
        runs: dict[str, list[dict]] = {name: [] for name in systems}
        for rep in range(reps):
            # Alternate the order, so that no system always runs first after a pause.
            order = list(systems.items()) if rep % 2 == 0 else list(systems.items())[::-1]
            for name, command in order:
                for attempt in range(2):  # a pair that others disturbed is measured again, once
                    record = {}
                    for n in (n1, n2):
                        state = self.quiet()
                        timed = run_timed(command(n, f"{name}-{rep}-{n}-{attempt}"), timeout=900)
                        others = timed.others_cores_during
                        record[str(n)] = {"wall_s": round(timed.wall_s, 2), **state,
                                          "others_cores_during": others}  # fmt: skip
                    disturbed = max(record[str(n)]["others_cores_during"] for n in (n1, n2))
                    if disturbed <= self.args.max_others:
                        break
                    print(f"  e2e {name} rep {rep}: others used {disturbed:.2f} cores; again")
                record["steps_per_s"] = (n2 - n1) / (
                    record[str(n2)]["wall_s"] - record[str(n1)]["wall_s"]
                )
                runs[name].append(record)
                print(f"  e2e {name} rep {rep}: {record['steps_per_s']:.1f} steps/s", flush=True)
        out = {"budgets": [n1, n2], "reps": reps, "threads": int(threads)}
        ours = runs["skilltransfer"]
        for name, records in runs.items():
            out[name] = {
                "steps_per_s": statistics.median(r["steps_per_s"] for r in records),
                # ours over this system within each repetition (the machine's speed drifts
                # over minutes; a ratio of neighbours drifts much less), then the median
                "ours_over_this": statistics.median(
                    a["steps_per_s"] / b["steps_per_s"] for a, b in zip(ours, records, strict=True)
                ),
                "runs": records,
            }
        return out

    def multigoal(self) -> dict:
        """Wall time of the default multigoal pretraining, then the issue's acceptance check
        on its policy: 100 stochastic episodes from the origin, counted per goal reached."""
        reps = 1 if self.args.quick else self.args.multigoal_reps
        extra = ["steps=300"] if self.args.quick else []
        walls, records = [], []
        for rep in range(reps):
            state = self.quiet()
            tag = f"multigoal-{rep}"
            timed = run_timed(self._pretrain(tag, "task=multigoal", f"name=multigoal{rep}", *extra))
            info = json.loads((self.scratch / tag / "run.json").read_text())
            evaluation = self.scratch / f"evaluate-{rep}"
            run_timed([
                SKILLTRANSFER, "evaluate", "--from", f"multigoal{rep}", "task=multigoal",
                "episodes=100", "figure=false", f"hydra.run.dir={evaluation}",
                f"registry={self.scratch / 'registry'}",
            ])  # fmt: skip
            summary = json.loads((evaluation / "summary.json").read_text())
            walls.append(timed.wall_s)
            records.append({"wall_s": round(timed.wall_s, 2), **state,
                            "others_cores_during": timed.others_cores_during,
                            "final_eval": info["eval_returns"][-1],
                            "at_goal_of_100": summary.get("at_goal"),
                            "goal_counts": summary.get("goal_counts")})  # fmt: skip
        return {"wall_s": statistics.median(walls), "runs": records}

    def _pretrain(self, tag: str, *overrides: str) -> list[str]:
        if not any(o.startswith("name=") for o in overrides):
            overrides = (*overrides, f"name={tag.split('-')[0]}")
        return [
            SKILLTRANSFER, "pretrain", *overrides,
            f"hydra.run.dir={self.scratch / tag}", f"registry={self.scratch / 'registry'}",
        ]  # fmt: skip


def table(results: dict) -> str:
    """The results as a Markdown table (the one docs/performance.md shows)."""
    rows: list[tuple[str, str, str, str]] = []

    def contention(record: dict) -> str:
        return f"{record['load1']:.2f} / {record.get('others_cores_during', 0):.2f}"

    if "env" in results:
        env = results["env"]
        for task, r in env["tasks"].items():
            rows.append((f"raw dm_control, {task} (steps/s)", f"{r['raw_steps_per_s']:.0f}", "",
                         contention(env)))  # fmt: skip
            rows.append((f"collection loop, {task} (steps/s)", f"{r['collect_steps_per_s']:.0f}",
                         f"{r['collect_over_raw']:.2f} of raw (target >= 0.50)",
                         contention(env)))  # fmt: skip
    if "update" in results:
        for r in results["update"].values():
            threads, mflop, lib = r["threads"], r["mflop_per_update"], r.get("cpu_matmul")
            rows.append((f"SQL updates/s, defaults, {threads} thread(s), {lib} layers",
                         f"{r['updates_per_s']:.0f}",
                         f"{r['fraction_of_ceiling']:.2f} of the matmul ceiling (target >= 0.40); "
                         f"{r['fraction_of_matmul_ceiling']:.2f} of torch.matmul's alone",
                         contention(r)))  # fmt: skip
            rows.append((f"  update GFLOP/s ({mflop:.0f} MFLOP/update), {threads} thread(s)",
                         f"{r['update_gflops']:.1f}",
                         f"ceiling {r['ceiling_gflops']:.1f} (best of "
                         f"{'/'.join(r['ceiling_libraries'])} per product), torch.matmul "
                         f"{r['matmul_ceiling_gflops']:.1f}; largest product alone "
                         f"{r['square_gemm_gflops']:.1f}", contention(r)))  # fmt: skip
    if "e2e" in results:
        e2e = results["e2e"]
        ours = e2e["skilltransfer"]["steps_per_s"]
        n1, n2 = e2e["budgets"]
        names = {
            "skilltransfer": "skilltransfer pretrain cheetah_run, defaults",
            "skilltransfer_threads1": "skilltransfer pretrain cheetah_run, threads=1",
            "sb3_sac_default": "SB3 SAC cheetah_run, SB3 defaults (256x256, batch 256)",
            "sb3_sac_128x128_batch128": "SB3 SAC cheetah_run, 128x128, batch 128",
        }
        for key, label in names.items():
            if key not in e2e:
                continue
            rate = e2e[key]["steps_per_s"]
            paired = e2e[key].get("ours_over_this", ours / rate)
            note = "" if key == "skilltransfer" else f"ours is {paired:.2f}x (paired median)"
            if key == "sb3_sac_default":
                note += " (target >= 1.5x)"
            last = e2e[key]["runs"][-1][str(n2)]
            rows.append((f"{label} (train steps/s, {n1}->{n2})", f"{rate:.1f}", note,
                         contention(last)))  # fmt: skip
    if "multigoal" in results:
        mg = results["multigoal"]
        last = mg["runs"][-1]
        goals = ", ".join(f"{n}" for n in (last.get("goal_counts") or {}).values())
        rows.append(("default multigoal pretrain, all four goals (s, wall)", f"{mg['wall_s']:.1f}",
                     f"target <= 60 s; then {last.get('at_goal_of_100')}/100 episodes at a goal "
                     f"(per goal: {goals})", contention(last)))  # fmt: skip
    lines = [
        "| figure | value | ratio / target | load1 / others' cores |",
        "| --- | ---: | --- | --- |",
        *[f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows],
    ]
    return "\n".join(lines)


def write_doc(path: Path, results: dict) -> None:
    text = path.read_text() if path.exists() else f"# Performance\n\n{BEGIN}\n{END}\n"
    if BEGIN not in text or END not in text:
        text += f"\n{BEGIN}\n{END}\n"
    m = results["machine"]
    body = (
        f"{BEGIN}\n"
        f"Run {results['date']} on {m['cpu']}, {m['cores']} cores; torch {m['torch']}, "
        f"MuJoCo {m.get('mujoco', '?')}, stable-baselines3 {m.get('stable_baselines3', '-')}, "
        f"GPU: {m['cuda'] or 'none'}. Harness: `{results['command']}` "
        f"({results['harness_s']:.0f} s).\n\n"
        f"{table(results)}\n{END}"
    )
    head, rest = text.split(BEGIN, 1)
    path.write_text(head + body + rest.split(END, 1)[1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny budgets, for development")
    parser.add_argument("--only", default="env,update,e2e,multigoal")
    parser.add_argument("--reps", type=int, default=3, help="repetitions per figure")
    parser.add_argument("--n1", type=int, default=2000, help="e2e: the smaller budget")
    parser.add_argument("--n2", type=int, default=4000, help="e2e: the larger budget")
    parser.add_argument("--multigoal-reps", type=int, default=1)
    parser.add_argument("--threads1", action="store_true", help="e2e also at threads=1")
    parser.add_argument("--max-load", type=float, default=1.2)
    parser.add_argument("--max-others", type=float, default=0.3, help="others' busy cores")
    parser.add_argument("--waits", type=int, default=3, help="60 s waits before going on")
    parser.add_argument(
        "--out", type=Path, default=None, help="default results/latest.json (--quick: quick.json)"
    )
    parser.add_argument("--doc", type=Path, default=REPO / "docs/performance.md")
    parser.add_argument("--no-doc", action="store_true")
    args = parser.parse_args()

    if args.quick:
        args.waits = 0
    if args.out is None:  # a --quick check never replaces the committed results
        args.out = REPO / "benchmarks/results" / ("quick.json" if args.quick else "latest.json")
    sections = args.only.split(",")
    unknown = sorted(set(sections) - {"env", "update", "e2e", "multigoal"})
    if unknown:
        print(f"run.py: unknown section {unknown[0]!r}; valid: env, update, e2e, multigoal")
        return 2
    if "e2e" in sections and importlib.util.find_spec("stable_baselines3") is None:
        print(
            "run.py: the e2e section needs Stable-Baselines3 and shimmy (the `bench` extra): "
            "run `make bench`, or `pip install -e '.[bench]'`, or leave e2e out with --only"
        )
        return 2
    # SIGTERM (a harness stopped from outside) runs the `finally` below like Ctrl-C does
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    harness = Harness(args)
    start = time.perf_counter()
    results: dict = {
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "command": "python benchmarks/run.py " + " ".join(sys.argv[1:]),
        "machine": machine(),
    }
    try:
        for section in sections:
            print(f"[{time.perf_counter() - start:5.0f} s] {section}", flush=True)
            results[section] = getattr(harness, section)()
    finally:
        shutil.rmtree(harness.scratch, ignore_errors=True)
    results["harness_s"] = time.perf_counter() - start
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(table(results))
    print(f"results: {args.out}")
    if not args.no_doc and not args.quick:
        write_doc(args.doc, results)
        print(f"table written to {args.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

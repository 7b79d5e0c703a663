"""SQL from scratch on dm_control beside the published SAC curves: `make results-learning`.

    python benchmarks/learning.py [--tasks T ...] [--seeds N] [--steps S] [--jobs J]
                                  [--label NAME] [--out DIR] [OVERRIDE ...]
    python benchmarks/learning.py --report-only [--out DIR] [--eval-modes EPISODES]

Training goes through compare-transfer's launcher (Hydra's multirun with compare_job, arm
scratch): joblib on this machine, or SLURM with `hydra/launcher=slurm`, so a cluster runs the
same benchmark at 5 seeds and 500k steps by changing `--seeds` and `--steps`. One sweep per
task (each task layers its own conf/task_defaults); OVERRIDEs are Hydra overrides passed to
every run and may be sweeps themselves (`agent.tau=0,0.005` runs both at every seed). Each
run lands in `<out>/runs/<task>/<label>/<overrides>,seed=N/` with run.json, config.yaml,
eval.csv (returns, wall-clock, diagnostics) and metrics.csv; finished folders are kept and
their seeds skipped, and a folder that a stopped session left unfinished is moved aside to
`<name>.unfinished-N` and its seed run again from step 0, so the same command continues a
benchmark over several sessions and `--report-only` rebuilds the tables and figures from all
finished runs. In docs/results/learning (the default `--out`) the run folders are git-ignored and
kept as runs.tar.xz: `python benchmarks/results_archive.py unpack learning
docs/results/learning` before `--report-only`, `... pack learning` after new runs.

The report (`<out>/README.md`, `summary.json`, one figure per task) groups runs by variant
(label plus the overrides other than the seed): mean +- sd and IQM with a 95% stratified
bootstrap CI at 20k, 50k and 100k steps, the ratio of the final to the best point of the mean
curve (sag), wall-clock minutes, and the SAC anchor at the same steps
(benchmarks/anchors/sac_dmc_state.csv: pytorch_sac, 3 seeds); and the return each variant
had reached after M wall-clock minutes (`--minutes`), since on 2 cores a variant that costs
more per step must earn it per minute.

`--learner sb3` runs the peer a user would pick instead, Stable-Baselines3 SAC at its defaults
(benchmarks/sb3_sac.py, the `bench` extra), on the same tasks and seeds with SQL's evaluation
protocol on the same episodes (deterministic, `--eval-episodes` every `--eval-interval` steps,
which should match the task defaults' `eval.*`: 5 every 5000 for cheetah and walker), one thread
per run, into `<out>/runs/<task>/sb3_sac/seed=N/`; `--learner both` runs the SQL sweep and the
SB3 queue side by side (`--jobs` each: `--jobs 1` on 2 cores), so the per-minute table compares
the two under the same machine load. Its variant in the report is `sb3_sac`.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import functools
import json
import shlex
import subprocess
import sys
import zlib
from collections import defaultdict
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
ANCHORS = REPO / "benchmarks" / "anchors" / "sac_dmc_state.csv"
DEFAULT_OUT = REPO / "docs" / "results" / "learning"
TASKS = ["cheetah_run", "walker_walk", "quadruped_walk"]
CHECKPOINTS = (20_000, 50_000, 100_000)
MINUTES = (10, 20, 30, 45)  # wall-clock checkpoints of the per-minute table (--minutes)
# The per-minute tables: summary key -> (clock, held, caption); see at_minute.
PER_MINUTE = {
    "minutes": (
        "wall_s",
        False,
        "Return per wall-clock minute: each run's last evaluation at or before M minutes (only"
        " runs that trained at least M minutes).",
    ),
    "held_minutes": (
        "wall_s",
        True,
        "Return held at M wall-clock minutes: the same, but a run that finished its budget"
        " before M counts with its last evaluation (what its user holds at M).",
    ),
    "cpu_minutes": (
        "cpu_s",
        False,
        "Return per CPU minute: as per wall-clock minute, on the run's own CPU time (one"
        " thread): its wall-clock on a quiet core, whatever else shared the machine.",
    ),
}
# keys that are the same for every run of an invocation: not part of a variant's name
FIXED_KEYS = [
    "task",
    "task_defaults",
    "arm",
    "steps",
    "registry",
    "jobs",
    "threads",
    "rollouts.eval",
]
ITEM_SEP = "__"  # between overrides in a run folder's name (values may hold commas)


def parse(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", nargs="+", default=TASKS)
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0 .. N-1")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--jobs", type=int, default=2, help="runs at a time (1 torch thread)")
    parser.add_argument("--label", default="defaults", help="names this invocation's variant")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--registry", type=Path, default=REPO / "runs" / "learning-registry")
    parser.add_argument("--report-only", action="store_true")
    parser.add_argument(
        "--learner",
        choices=["sql", "sb3", "both"],
        default="sql",
        help="sb3: Stable-Baselines3 SAC at its defaults (the `bench` extra) on the same tasks, "
        "seeds and evaluation protocol; both: the SQL and SB3 queues side by side, --jobs each",
    )
    parser.add_argument("--eval-interval", type=int, default=5000, help="sb3 arm's evaluations")
    parser.add_argument("--eval-episodes", type=int, default=5, help="sb3 arm's evaluations")
    parser.add_argument(
        "--eval-modes",
        type=int,
        default=0,
        metavar="EPISODES",
        help="evaluate each finished run's checkpoint on EPISODES fresh episodes, deterministic "
        "(xi = 0) and stochastic, into its folder's eval_modes.json (needs --registry)",
    )
    parser.add_argument(
        "--minutes",
        type=float,
        nargs="+",
        default=list(MINUTES),
        help="wall-clock minutes at which the report compares variants (return per minute)",
    )
    args, overrides = parser.parse_known_args(argv)
    bad = [o for o in overrides if "=" not in o]
    if bad:
        parser.error(f"expected Hydra overrides key=value, got {bad}")
    if args.seeds < 1 or args.steps < 1 or args.jobs < 1:
        parser.error("--seeds, --steps and --jobs must be >= 1")
    if any(m <= 0 for m in args.minutes):
        parser.error("--minutes must be > 0")
    return args, overrides


def train(args: argparse.Namespace, overrides: list[str]) -> None:
    """The SQL sweep, the SB3 queue, or both at once (each in its own thread of processes)."""
    if args.learner == "sql":
        train_sql(args, overrides)
    elif args.learner == "sb3":
        train_sb3(args)
    else:
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            sb3 = pool.submit(train_sb3, args)
            train_sql(args, overrides)
            sb3.result()


def train_sb3(args: argparse.Namespace) -> None:
    """SB3 SAC at its defaults, one thread per run, `--jobs` at a time, into
    `<out>/runs/<task>/sb3_sac/seed=N/` (finished folders are kept and unfinished ones set
    aside, as for SQL)."""
    commands = []
    for task in args.tasks:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            folder = args.out / "runs" / task / "sb3_sac" / f"seed={seed}"
            if (folder / "run.json").exists():
                continue
            set_aside(folder)
            commands.append([
                sys.executable, str(REPO / "benchmarks" / "sb3_sac.py"), "--task", task,
                "--seed", str(seed), "--steps", str(args.steps), "--threads", "1",
                "--out", str(folder), "--eval-interval", str(args.eval_interval),
                "--eval-episodes", str(args.eval_episodes),
                "--fresh-episodes", str(args.eval_modes or 10),
            ])  # fmt: skip
    with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
        for command, code in zip(commands, pool.map(run_logged, commands)):
            if code:
                print(f"learning: sb3 run failed ({code}): {shlex.join(command)}", file=sys.stderr)


def run_logged(command: list[str]) -> int:
    """Run one SB3 job, its output into its run folder's log."""
    folder = Path(command[command.index("--out") + 1])
    folder.mkdir(parents=True, exist_ok=True)
    print("learning:", shlex.join(command), flush=True)
    with (folder / "sb3.log").open("w") as log:
        return subprocess.call(command, stdout=log, stderr=subprocess.STDOUT)


def train_sql(args: argparse.Namespace, overrides: list[str]) -> None:
    from skilltransfer.config import task_defaults_overrides
    from skilltransfer.workflows.compare import multirun

    for task in args.tasks:
        sweep_dir = (args.out / "runs" / task / args.label).resolve()
        todo = seeds_to_run(
            sweep_dir, range(args.first_seed, args.first_seed + args.seeds), overrides
        )
        if not todo:
            print(f"learning: every seed of {task}/{args.label} has finished", flush=True)
            continue
        seeds = ",".join(str(seed) for seed in todo)
        sweep = [
            *task_defaults_overrides(task),
            f"task={task}",
            "arm=scratch",
            f"seed={seeds}",
            f"steps={args.steps}",
            f"jobs={args.jobs}",
            "threads=1",
            "rollouts.eval=false",  # curves, not videos: keeps the committed folders small
            f"registry={args.registry.resolve()}",  # kept out of the user's registry
            *overrides,
            f"hydra.sweep.dir={sweep_dir}",
            "hydra.sweep.subdir=${hydra.job.override_dirname}",
            "hydra.job.config.override_dirname.exclude_keys=[" + ",".join(FIXED_KEYS) + "]",
            f"hydra.job.config.override_dirname.item_sep={ITEM_SEP}",
        ]
        if not any(o.startswith("hydra/launcher=") for o in overrides):
            sweep.append(f"hydra.launcher.n_jobs={args.jobs}")
        print("learning:", shlex.join(sweep), flush=True)
        failed = [job for job in multirun(sweep) if job.status.name != "COMPLETED"]
        if failed:
            print(f"learning: {len(failed)} runs of {task} failed", file=sys.stderr)


def seeds_to_run(sweep_dir: Path, seeds: range, overrides: list[str]) -> list[int]:
    """The seeds without a finished run in `sweep_dir`. A finished run's run.json names its
    final checkpoint; a folder a killed session left without one is moved aside to
    `<name>.unfinished-N` (kept, never deleted) and its seed runs again from step 0, since a
    resumed run's wall clock would not be one run's. With sweeping OVERRIDEs (a comma in a
    value) the folder names are Hydra's to choose, so every seed runs."""
    if any("," in o for o in overrides):
        return list(seeds)
    fixed = {o.split("=", 1)[0] for o in overrides if o.split("=", 1)[0] in FIXED_KEYS}
    variant = sorted(o for o in overrides if o.split("=", 1)[0] not in fixed)
    todo = []
    for seed in seeds:
        # Hydra's override_dirname: the overrides sorted, joined by ITEM_SEP
        folder = sweep_dir / ITEM_SEP.join(sorted([*variant, f"seed={seed}"]))
        run_json = folder / "run.json"
        if run_json.is_file() and "checkpoint" in json.loads(run_json.read_text()):
            continue
        set_aside(folder)
        todo.append(seed)
    return todo


def set_aside(folder: Path) -> None:
    """Move an unfinished run folder, if there is one, to `<name>.unfinished-N`, so that its
    seed can run again from step 0 without losing what was saved (the report skips it)."""
    if not folder.exists():
        return
    n = 1
    while folder.with_name(f"{folder.name}.unfinished-{n}").exists():
        n += 1
    aside = folder.with_name(f"{folder.name}.unfinished-{n}")
    folder.rename(aside)
    print(f"learning: {folder.name} did not finish: moved to {aside.name}", flush=True)


def evaluate_modes(out: Path, registry: Path, episodes: int) -> None:
    """Deterministic against stochastic evaluation of every finished run's final checkpoint,
    on the same fresh episodes (environment seed 20000 + i), into `eval_modes.json`."""
    from skilltransfer.envs import ObservationFlattener, make_env
    from skilltransfer.episodes import run_episode
    from skilltransfer.policy import load_policy

    for run_json in sorted((out / "runs").glob("*/*/*/run.json")):
        info = json.loads(run_json.read_text())
        target = run_json.parent / "eval_modes.json"
        if "checkpoint" not in info or target.exists():
            continue
        result: dict = {"checkpoint": info["checkpoint"], "episodes": episodes}
        # one load: deterministic acting draws no noise, so the stochastic pass starts from
        # the same generator state as a freshly loaded policy
        policy = load_policy(info["checkpoint"], registry, seed=0)
        for mode, deterministic in (("deterministic", True), ("stochastic", False)):
            returns = []
            for i in range(episodes):
                env = make_env(info["task"], seed=20_000 + i)
                flatten = ObservationFlattener(env.observation_spec())
                act = functools.partial(policy.act, deterministic=deterministic)
                returns.append(run_episode(env, flatten, act).return_)
            result[mode] = {"mean": float(np.mean(returns)), "returns": returns}
        target.write_text(json.dumps(result, indent=2))
        det, sto = result["deterministic"]["mean"], result["stochastic"]["mean"]
        print(f"learning: {run_json.parent.name}: {det:.1f} deterministic, {sto:.1f} stochastic")


# Reading runs -----------------------------------------------------------------------------
def read_eval(path: Path) -> dict[str, np.ndarray]:
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))

    def column(key: str) -> np.ndarray:
        return np.array([float(r[key]) if r.get(key) not in (None, "") else np.nan for r in rows])

    keys = rows[0].keys() if rows else []
    return {key: column(key) for key in keys}


def load_runs(out: Path) -> dict[str, dict[str, list[dict]]]:
    """task -> variant -> runs (each: seed, eval columns, metrics columns)."""
    found: dict[str, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for run_json in sorted((out / "runs").glob("*/*/*/run.json")):
        folder = run_json.parent
        info = json.loads(run_json.read_text())
        finished = "checkpoint" in info or info.get("finished") is True  # SQL | the SB3 arm
        if not finished or not (folder / "eval.csv").exists():
            continue  # unfinished: a run that was stopped before its final save
        task, label = folder.parent.parent.name, folder.parent.name
        extra = [p for p in folder.name.split(ITEM_SEP) if p and not p.startswith("seed=")]
        variant = " ".join([label, *extra])
        run = {"seed": info["seed"], "eval": read_eval(folder / "eval.csv"), "dir": folder}
        if (folder / "eval_modes.json").exists():
            run["modes"] = json.loads((folder / "eval_modes.json").read_text())
        if (folder / "metrics.csv").exists():
            run["metrics"] = read_eval(folder / "metrics.csv")
        found[task][variant].append(run)
    return found


def read_anchors(task: str) -> dict[int, list[float]]:
    """env_step -> the SAC seeds' evaluation returns at that step."""
    out: dict[int, list[float]] = defaultdict(list)
    if not ANCHORS.exists():
        return out
    with ANCHORS.open(newline="") as f:
        for row in csv.DictReader(f):
            if row["task"] == task:
                out[int(row["env_step"])].append(float(row["eval_return"]))
    return dict(sorted(out.items()))


# Statistics -------------------------------------------------------------------------------
def at_step(run: dict, step: int) -> float:
    """The evaluation return at exactly `step` (nan where the run has no such evaluation)."""
    steps, returns = run["eval"]["env_steps"], run["eval"]["return_mean"]
    hit = np.nonzero(steps == step)[0]
    return float(returns[hit[0]]) if hit.size else np.nan


def at_minute(run: dict, minutes: float, clock: str = "wall_s", held: bool = False) -> float:
    """The last evaluation return at or before `minutes` of wall-clock (`clock="cpu_s"`: of
    the run's CPU time, what one thread's wall-clock is on a quiet core); nan where the run
    trained for less than `minutes`: its final return is not what it would have reached.
    `held=True` counts such a (finished) run at its last evaluation instead: what its user
    holds at `minutes`, the reading for runs of one budget that both ended before M."""
    wall, returns = run["eval"].get(clock), run["eval"]["return_mean"]
    if wall is None or wall.size == 0:
        return np.nan
    if wall[-1] < minutes * 60:
        return float(returns[-1]) if held else np.nan
    return float(returns[np.nonzero(wall <= minutes * 60)[0][-1]])


def iqm_ci(values: np.ndarray, reps: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    from skilltransfer.report.bootstrap import percentile_interval, stratified_bootstrap
    from skilltransfer.report.metrics import iqm

    rng = np.random.default_rng([seed, zlib.crc32(b"learning")])
    replicates = stratified_bootstrap(iqm, [values], reps, rng)
    low, high = percentile_interval(replicates)
    return float(iqm(values)), float(low), float(high)


def summarise(
    task: str, variant: str, runs: list[dict], minutes: tuple[float, ...] = MINUTES
) -> dict:
    row: dict = {"task": task, "variant": variant, "seeds": sorted(r["seed"] for r in runs)}
    for key, (clock, held, _) in PER_MINUTE.items():
        row[key] = {}
        for m in minutes:
            values = [v for v in (at_minute(r, m, clock, held) for r in runs) if np.isfinite(v)]
            if values:
                sd = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
                row[key][f"{m:g}"] = {
                    "n": len(values), "mean": float(np.mean(values)), "sd": sd,
                    "median": float(np.median(values)),
                }  # fmt: skip
    for step in CHECKPOINTS:
        values = np.array([at_step(r, step) for r in runs])
        values = values[np.isfinite(values)]
        if values.size == 0:
            continue
        value, low, high = iqm_ci(values)
        row[str(step)] = {
            "n": int(values.size),
            "mean": float(values.mean()),
            "sd": float(values.std(ddof=1)) if values.size > 1 else 0.0,
            "iqm": value,
            "iqm_ci": [low, high],
            "per_seed": values.tolist(),
        }
    steps, curves = aligned(runs, "return_mean")
    if curves.size:
        mean_curve = curves.mean(axis=0)
        best = float(mean_curve.max())
        row["final_over_best"] = float(mean_curve[-1] / best) if best > 0 else None
        row["final_step"] = int(steps[-1])
        walls = [r["eval"]["wall_s"][-1] for r in runs if "wall_s" in r["eval"]]
        if walls:
            row["wall_min"] = float(np.mean(walls) / 60)
        modes = [r["modes"] for r in runs if "modes" in r]
        if modes:
            row["final_deterministic"] = float(np.mean([m["deterministic"]["mean"] for m in modes]))
            row["final_stochastic"] = float(np.mean([m["stochastic"]["mean"] for m in modes]))
            row["modes_runs"] = len(modes)
        for key in ("q_gap", "particle_std", "saturation"):
            _, diag = aligned(runs, key)
            if diag.size and np.isfinite(diag).any():
                row[f"{key}_final"] = float(np.nanmean(diag[:, -1]))
    return row


def aligned(runs: list[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    """The evaluation steps every run has, and `key` there, (seeds, steps)."""
    if not runs or any(key not in r["eval"] for r in runs):
        return np.array([]), np.empty((0, 0))
    common = set(runs[0]["eval"]["env_steps"].tolist())
    for run in runs[1:]:
        common &= set(run["eval"]["env_steps"].tolist())
    steps = np.array(sorted(common))
    rows = []
    for run in runs:
        index = {s: i for i, s in enumerate(run["eval"]["env_steps"].tolist())}
        rows.append([run["eval"][key][index[s]] for s in steps])
    return steps, np.array(rows, float)


# Figures ----------------------------------------------------------------------------------
def figure(task: str, variants: dict[str, list[dict]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # Variant labels are long: one legend for the four panels, below them, sized to fit.
    legend_inches = 0.22 * (len(variants) + 1) + 0.2
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5 + legend_inches))
    by_step, by_wall, q_ax, spread_ax = axes.ravel()
    anchors = read_anchors(task)
    if anchors:
        steps = np.array([s for s in anchors if s <= max_step(variants)] or list(anchors)[:1])
        values = [np.array(anchors[s]) for s in steps]
        mean = np.array([v.mean() for v in values])
        sd = np.array([v.std(ddof=1) if v.size > 1 else 0 for v in values])
        by_step.plot(steps, mean, "k--", label=f"SAC (pytorch_sac, {len(values[0])} seeds)")
        by_step.fill_between(steps, mean - sd, mean + sd, color="k", alpha=0.08)
    for variant, runs in sorted(variants.items()):
        steps, curves = aligned(runs, "return_mean")
        if not curves.size:
            continue
        learner = "SB3 SAC" if variant.startswith("sb3_sac") else "SQL"
        label = f"{learner} {variant} ({len(runs)} seeds)"
        # the band is +- the sample sd (ddof 1) for every curve, the SAC anchor's included
        mean = curves.mean(axis=0)
        sd = curves.std(axis=0, ddof=1) if len(curves) > 1 else np.zeros_like(mean)
        (line,) = by_step.plot(steps, mean, label=label)
        by_step.fill_between(steps, mean - sd, mean + sd, color=line.get_color(), alpha=0.15)
        for run in runs:
            if "wall_s" in run["eval"]:
                by_wall.plot(
                    run["eval"]["wall_s"] / 60, run["eval"]["return_mean"],
                    color=line.get_color(), alpha=0.6, lw=1,
                )  # fmt: skip
        _, q = aligned(runs, "q_eval")
        _, g = aligned(runs, "return_discounted")
        if q.size and np.isfinite(q).any():
            q_ax.plot(steps, np.nanmean(q, axis=0), color=line.get_color(), label=variant)
            q_ax.plot(steps, np.nanmean(g, axis=0), color=line.get_color(), ls=":")
        _, spread = aligned(runs, "particle_std")
        _, saturation = aligned(runs, "saturation")
        if spread.size and np.isfinite(spread).any():
            spread_ax.plot(steps, np.nanmean(spread, axis=0), color=line.get_color())
            spread_ax.plot(steps, np.nanmean(saturation, axis=0), color=line.get_color(), ls=":")
    by_step.set(xlabel="environment steps", ylabel="evaluation return", title=f"{task}")
    by_wall.set(
        xlabel="wall-clock minutes (1 torch thread, 2 runs sharing 2 cores)",
        ylabel="evaluation return",
        title="return against wall-clock time (one line per seed)",
    )
    q_ax.set(
        xlabel="environment steps",
        ylabel="reward units",
        title="Q(s,a)/reward_scale (solid) vs discounted return collected (dotted)",
    )
    spread_ax.set(
        xlabel="environment steps",
        title="sampler: particle std (solid), fraction of |a|>0.99 (dotted)",
    )
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
        ax.title.set_fontsize(10)
    handles, labels = by_step.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower left", fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, legend_inches / fig.get_figheight(), 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def max_step(variants: dict[str, list[dict]]) -> float:
    return max(float(r["eval"]["env_steps"].max()) for runs in variants.values() for r in runs)


# The report -------------------------------------------------------------------------------
def fmt_cell(entry: dict | None) -> str:
    if not entry:
        return "-"
    low, high = entry["iqm_ci"]
    return (
        f"{entry['mean']:.0f} +- {entry['sd']:.0f} (IQM {entry['iqm']:.0f} "
        f"[{low:.0f}, {high:.0f}], n={entry['n']})"
    )


def anchor_cell(task: str, step: int) -> str:
    values = read_anchors(task).get(step)
    if not values:
        return "-"
    return f"{np.mean(values):.0f} +- {np.std(values, ddof=1):.0f}"


def report(out: Path, minutes: tuple[float, ...] = MINUTES) -> dict:
    found = load_runs(out)
    rows = [
        summarise(task, variant, runs, minutes)
        for task, variants in sorted(found.items())
        for variant, runs in sorted(variants.items())
    ]
    for task, variants in found.items():
        figure(task, variants, out / f"{task}.png")
    lines = [
        "# SQL from scratch against SAC on dm_control",
        "",
        "Generated by `python benchmarks/learning.py --report-only` from the run folders under",
        "`runs/` here (each holds its config.yaml, run.json with versions, eval.csv, metrics.csv;",
        "in docs/results/learning they are kept in runs.tar.xz, one row each in runs.csv: unpack",
        "with `python benchmarks/results_archive.py unpack learning docs/results/learning`).",
        "Evaluation: deterministic (sampler noise xi = 0) unless the variant says otherwise,",
        "5 episodes every 5k steps (SB3 SAC: its mean action). Cells: mean +- sample sd",
        "(ddof 1) over seeds (IQM [95% bootstrap CI], n); figure bands: +- the same sd.",
        "`final/best`: last point of the mean curve over its best point (1.0 = no sag).",
        "Wall-clock: 1 torch thread per run, two runs side by side on the 2-core machine.",
        "",
        "| task | variant | 20k | 50k | 100k | final/best | wall min | Q gap | spread | sat. |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for task in sorted(found):
        lines.append(
            f"| {task} | **SAC anchor** | {anchor_cell(task, 20_000)} | "
            f"{anchor_cell(task, 60_000)} (60k) | {anchor_cell(task, 100_000)} | | | | | |"
        )
        for row in (r for r in rows if r["task"] == task):

            def num(key: str, digits: int = 2, row: dict = row) -> str:
                value = row.get(key)
                return "-" if value is None else f"{value:.{digits}f}"

            lines.append(
                f"| {task} | {row['variant']} | "
                + " | ".join(fmt_cell(row.get(str(s))) for s in CHECKPOINTS)
                + f" | {num('final_over_best')} | {num('wall_min', 1)} | {num('q_gap_final', 1)}"
                f" | {num('particle_std_final')} | {num('saturation_final')} |"
            )
    for key, (_, _, caption) in PER_MINUTE.items():
        if not any(row[key] for row in rows):
            continue  # runs from before eval.csv had cpu_s
        lines += [
            "",
            caption + " Median; mean +- sample sd (n); `--minutes` sets M.",
            "",
            "| task | variant | " + " | ".join(f"{m:g} min" for m in minutes) + " |",
            "| --- | --- | " + " | ".join("---" for _ in minutes) + " |",
        ]
        for row in rows:
            cells = []
            for m in minutes:
                e = row[key].get(f"{m:g}")
                text = (
                    f"{e['median']:.0f}; {e['mean']:.0f} +- {e['sd']:.0f} (n={e['n']})" if e else ""
                )
                cells.append(text or "-")
            lines.append(f"| {row['task']} | {row['variant']} | " + " | ".join(cells) + " |")
    moded = [r for r in rows if "final_deterministic" in r]
    if moded:
        lines += [
            "",
            "Deterministic (xi = 0) against stochastic evaluation of each run's final checkpoint,",
            "on the same fresh episodes (`--eval-modes N`; mean over runs of each run's mean):",
            "",
            "| task | variant | runs | deterministic | stochastic |",
            "| --- | --- | --- | --- | --- |",
        ]
        lines += [
            f"| {r['task']} | {r['variant']} | {r['modes_runs']} | "
            f"{r['final_deterministic']:.1f} | {r['final_stochastic']:.1f} |"
            for r in moded
        ]
    lines += ["", *[f"![{task}]({task}.png)" for task in sorted(found)], ""]
    out.mkdir(parents=True, exist_ok=True)
    (out / "README.md").write_text("\n".join(lines))
    (out / "summary.json").write_text(json.dumps(rows, indent=2))
    print(f"learning: report {out / 'README.md'} ({len(rows)} variants)")
    return {"rows": rows}


def main(argv: list[str] | None = None) -> int:
    args, overrides = parse(sys.argv[1:] if argv is None else argv)
    if not args.report_only:
        train(args, overrides)
    if args.eval_modes:
        evaluate_modes(args.out, args.registry, args.eval_modes)
    report(args.out, tuple(args.minutes))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""benchmarks/learning.py's report: tables and figures from run folders (no training here)."""

import csv
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

SPEC = importlib.util.spec_from_file_location(
    "learning_benchmark", Path(__file__).resolve().parent.parent / "benchmarks" / "learning.py"
)
learning = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(learning)

FIELDS = ["env_steps", "return_mean", "return_std", "episodes", "wall_s", "cpu_s", "q_eval",
          "return_discounted", "q_gap", "particle_std", "saturation"]  # fmt: skip


def fake_run(root: Path, variant: str, seed: int, curve: list[float], finished: bool = True):
    folder = root / "runs" / "cheetah_run" / "wave" / f"{variant}__seed={seed}"
    folder.mkdir(parents=True)
    with (folder / "eval.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, FIELDS)
        writer.writeheader()
        for i, value in enumerate(curve):
            writer.writerow({
                "env_steps": i * 10_000, "return_mean": value, "return_std": 0, "episodes": 5,
                "wall_s": 60.0 * i, "cpu_s": 30.0 * i, "q_eval": value / 10,
                "return_discounted": value / 12, "q_gap": value / 60, "particle_std": 0.3,
                "saturation": 0.5,
            })  # fmt: skip
    info = {"seed": seed, "task": "cheetah_run"}
    if finished:
        info["checkpoint"] = f"x@v{seed + 1}"
    (folder / "run.json").write_text(json.dumps(info))


def test_report_tables_mean_sd_iqm_sag_and_anchor(tmp_path):
    curves = {0: [0, 50, 100, 150, 200, 180, 190, 170, 160, 150, 120],
              1: [0, 40, 90, 120, 150, 160, 170, 180, 170, 160, 150],
              2: [0, 60, 80, 100, 130, 140, 150, 160, 170, 180, 190]}  # fmt: skip
    for seed, curve in curves.items():
        fake_run(tmp_path, "agent.tau=0.005", seed, curve)
    fake_run(tmp_path, "agent.tau=0.005", 3, [0, 1], finished=False)  # stopped: left out
    rows = learning.report(tmp_path)["rows"]
    (row,) = rows
    assert row["seeds"] == [0, 1, 2]
    at_100k = np.array([c[10] for c in curves.values()])
    assert row["100000"]["mean"] == pytest.approx(at_100k.mean())
    assert row["100000"]["sd"] == pytest.approx(at_100k.std(ddof=1))
    assert row["100000"]["iqm"] == pytest.approx(at_100k.mean())  # 3 seeds: IQM keeps all
    low, high = row["100000"]["iqm_ci"]
    assert at_100k.min() <= low <= high <= at_100k.max()
    mean_curve = np.mean(list(curves.values()), axis=0)
    assert row["final_over_best"] == pytest.approx(mean_curve[-1] / mean_curve.max())
    assert row["wall_min"] == pytest.approx(10.0)
    text = (tmp_path / "README.md").read_text()
    assert "| cheetah_run | **SAC anchor** | 59 +- 3 |" in text  # from the anchors CSV
    assert "wave agent.tau=0.005" in text
    assert (tmp_path / "cheetah_run.png").stat().st_size > 10_000


def test_report_compares_variants_at_the_same_wall_clock_minutes(tmp_path):
    # fake_run evaluates every minute (10k steps); the slow variant reaches each step later
    fake_run(tmp_path, "fast", 0, [0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100])
    fake_run(tmp_path, "fast", 1, [0, 30, 40, 50, 60, 70, 80, 90, 100, 110, 120])
    slow = tmp_path / "runs" / "cheetah_run" / "wave" / "slow__seed=0"
    fake_run(tmp_path, "slow", 0, [0, 50, 100])
    eval_csv = (slow / "eval.csv").read_text().splitlines()
    rows = [line.split(",") for line in eval_csv[1:]]
    for i, row in enumerate(rows):
        row[4] = str(240.0 * i)  # 4 minutes per 10k steps
    (slow / "eval.csv").write_text("\n".join([eval_csv[0], *(",".join(r) for r in rows)]))

    rows = {r["variant"]: r for r in learning.report(tmp_path, minutes=(2.5, 8, 11))["rows"]}
    fast, slow_row = rows["wave fast"]["minutes"], rows["wave slow"]["minutes"]
    # the last evaluation at or before M minutes: 2 min for both fast seeds at 2.5 min
    assert fast["2.5"] == {
        "n": 2, "mean": 30.0, "sd": pytest.approx(np.std([20, 40], ddof=1)), "median": 30.0
    }  # fmt: skip
    assert slow_row["2.5"]["mean"] == 0.0  # its first 10k ended at 4 min
    assert slow_row["8"] == {"n": 1, "mean": 100.0, "sd": 0.0, "median": 100.0}
    assert fast["8"]["mean"] == pytest.approx(90.0)
    # runs that trained for less than M minutes are left out, not counted at their final
    assert "11" not in fast and "11" not in slow_row
    # ... except in the table of what a user holds at M: a finished run at its last evaluation
    held, slow_held = rows["wave fast"]["held_minutes"], rows["wave slow"]["held_minutes"]
    assert held["11"] == {
        "n": 2, "mean": 110.0, "sd": pytest.approx(np.std([100, 120], ddof=1)), "median": 110.0
    }  # fmt: skip
    assert slow_held["11"]["mean"] == 100.0 and held["2.5"] == fast["2.5"]
    text = (tmp_path / "README.md").read_text()
    assert "| 2.5 min | 8 min | 11 min |" in text
    assert "| cheetah_run | wave slow | 0; 0 +- 0 (n=1) | 100; 100 +- 0 (n=1) | - |" in text
    # CPU minutes (the fake runs' CPU time is half their wall-clock): the fast seeds had done
    # 5 evaluations' worth at 2.5 CPU minutes; the slow run's 1 CPU minute is under 2.5
    cpu = rows["wave fast"]["cpu_minutes"]
    assert cpu["2.5"]["mean"] == 60.0 and cpu["2.5"]["median"] == 60.0
    assert "2.5" not in rows["wave slow"]["cpu_minutes"]
    assert "Return per CPU minute" in text and "Return held at M wall-clock minutes" in text
    held_row = (
        "| cheetah_run | wave slow | 0; 0 +- 0 (n=1) | 100; 100 +- 0 (n=1) | 100; 100 +- 0 (n=1) |"
    )
    assert held_row in text


def test_sb3_runs_are_their_own_variant_beside_sql(tmp_path):
    fake_run(tmp_path, "agent.tau=0.005", 0, [0, 10, 20])
    sb3 = tmp_path / "runs" / "cheetah_run" / "sb3_sac" / "seed=0"
    sb3.mkdir(parents=True)
    with (sb3 / "eval.csv").open("w", newline="") as f:
        f.write("env_steps,return_mean,return_std,episodes,wall_s\n0,1,0,5,0\n10000,7,0,5,60\n")
    (sb3 / "run.json").write_text(json.dumps({"seed": 0, "task": "cheetah_run"}))
    assert {r["variant"] for r in learning.report(tmp_path)["rows"]} == {"wave agent.tau=0.005"}
    (sb3 / "run.json").write_text(json.dumps({"seed": 0, "task": "cheetah_run", "finished": True}))
    rows = {r["variant"]: r for r in learning.report(tmp_path, minutes=(1,))["rows"]}
    assert rows["sb3_sac"]["minutes"]["1"] == {"n": 1, "mean": 7.0, "sd": 0.0, "median": 7.0}
    assert rows["sb3_sac"]["seeds"] == [0]


def test_sb3_queue_runs_each_missing_seed_once_with_one_thread(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(learning, "run_logged", lambda command: calls.append(command) or 0)
    done = tmp_path / "runs" / "walker_walk" / "sb3_sac" / "seed=11"
    done.mkdir(parents=True)
    (done / "run.json").write_text("{}")  # finished folders are kept, not rerun
    args, _ = learning.parse(
        ["--learner", "sb3", "--tasks", "cheetah_run", "walker_walk", "--seeds", "2",
         "--first-seed", "10", "--steps", "3000", "--out", str(tmp_path)]
    )  # fmt: skip
    learning.train(args, [])
    runs = {(c[c.index("--task") + 1], c[c.index("--seed") + 1]) for c in calls}
    assert runs == {("cheetah_run", "10"), ("cheetah_run", "11"), ("walker_walk", "10")}
    for command in calls:
        assert command[command.index("--threads") + 1] == "1"
        assert command[command.index("--steps") + 1] == "3000"
        assert command[command.index("--eval-interval") + 1] == "5000"


def test_sql_sweep_skips_finished_seeds_and_sets_unfinished_ones_aside(tmp_path):
    """A second session's same command: seed 0 finished (skipped), seed 1 was killed (its
    folder kept as .unfinished-1, the seed runs again), seed 2 never started."""
    fake_run(tmp_path, "agent.tau=0.005", 0, [0, 10])
    fake_run(tmp_path, "agent.tau=0.005", 1, [0, 5], finished=False)
    sweep = tmp_path / "runs" / "cheetah_run" / "wave"
    overrides = ["agent.tau=0.005", "steps=100"]  # steps: a fixed key, not in folder names
    assert learning.seeds_to_run(sweep, range(3), overrides) == [1, 2]
    assert (sweep / "agent.tau=0.005__seed=0" / "run.json").exists()
    assert not (sweep / "agent.tau=0.005__seed=1").exists()
    assert (sweep / "agent.tau=0.005__seed=1.unfinished-1" / "eval.csv").exists()
    fake_run(tmp_path, "agent.tau=0.005", 1, [0, 7], finished=False)  # killed once more
    assert learning.seeds_to_run(sweep, range(2), overrides) == [1]
    assert (sweep / "agent.tau=0.005__seed=1.unfinished-2").exists()
    (kept,) = learning.load_runs(tmp_path)["cheetah_run"]["wave agent.tau=0.005"]
    assert kept["seed"] == 0  # the set-aside folders are not runs of the report
    assert learning.seeds_to_run(sweep, range(2), ["agent.tau=0,0.005"]) == [0, 1]  # a sweep


@pytest.mark.slow
def test_sb3_arm_writes_a_run_folder_on_sql_evaluation_episodes(tmp_path):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("shimmy")
    import subprocess
    import sys

    out = tmp_path / "seed=3"
    script = Path(learning.__file__).parent / "sb3_sac.py"
    subprocess.run(
        [sys.executable, str(script), "--steps", "1200", "--threads", "1", "--seed", "3",
         "--out", str(out), "--eval-interval", "400", "--eval-episodes", "1",
         "--fresh-episodes", "2"],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    evals = learning.read_eval(out / "eval.csv")
    assert evals["env_steps"].tolist() == [0, 400, 800, 1200]
    assert np.all(np.diff(evals["wall_s"]) > 0)
    assert json.loads((out / "run.json").read_text())["finished"] is True
    modes = json.loads((out / "eval_modes.json").read_text())
    assert len(modes["deterministic"]["returns"]) == 2 == len(modes["stochastic"]["returns"])

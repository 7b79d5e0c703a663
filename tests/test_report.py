"""Transfer report: metrics with known answers, bootstrap behaviour, the --runs round trip.

Curves here are synthetic: lines and step functions whose jumpstart, AUC, time to threshold and
ratio can be worked out by hand.
"""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path

import numpy as np
import pytest

from skilltransfer.errors import UserError
from skilltransfer.report import build_report, compare, find_runs, group_by_arm, load_run
from skilltransfer.report.bootstrap import rliable_version
from skilltransfer.report.metrics import (
    auc,
    final,
    iqm,
    jumpstart,
    learning_auc,
    median_time,
    probability_of_improvement,
    time_to_threshold,
    transfer_ratio,
)
from skilltransfer.report.plots import arm_label
from skilltransfer.report.render import dump_json
from skilltransfer.report.runs import Run, align_curves

REF = "cheetah_run_any@v1"
STEPS = np.arange(0, 101, 10, dtype=float)  # 11 evaluations, 0..100 env steps


def make_run(arm: str, seed: int, returns, steps=STEPS, task: str = "cheetah_run") -> Run:
    """An in-memory run, as `load_run` would produce it."""
    return Run(
        path=Path(f"/runs/{arm}/{seed}"),
        arm=arm,
        task=task,
        seed=seed,
        steps=np.asarray(steps, float),
        returns=np.asarray(returns, float),
        config={},
        source=None if arm == "scratch" else arm,
    )


def write_run(
    folder: Path,
    arm: str,
    seed: int,
    returns,
    steps=STEPS,
    task: str = "cheetah_run",
    **recorded,
) -> Path:
    """A run folder on disk in the training code's format; `recorded` adds run.json keys, or,
    as `final_returns`, writes final_eval.json."""
    folder.mkdir(parents=True)
    rows = ["env_steps,return_mean,return_std,episodes"]
    rows += [f"{int(s)},{float(r)!r},1.0,10" for s, r in zip(steps, returns, strict=True)]
    (folder / "eval.csv").write_text("\n".join(rows) + "\n")
    info = {
        "task": task,
        "seed": seed,
        "arm": arm,
        "source": None if arm == "scratch" else arm,
        "config": {"seed": seed, "lr": 3e-4},
        "provenance": {"git": "abc123"},
        "checkpoint": f"cheetah_run_{arm}_{seed}@v1",
    }
    final_returns = recorded.pop("final_returns", None)
    if final_returns is not None:
        final_eval = {"env_steps": int(steps[-1]), "returns": list(final_returns)}
        (folder / "final_eval.json").write_text(json.dumps(final_eval))
    info.update(recorded)
    (folder / "run.json").write_text(json.dumps(info))
    (folder / "config.yaml").write_text(f"seed: {seed}\nlr: 0.0003\n")
    return folder


def noisy_runs(arm: str, seeds: int, level: float, rng: np.random.Generator) -> list[Run]:
    """Curves rising linearly to `level`, with seed-to-seed noise."""
    return [
        make_run(arm, s, STEPS / 100 * level + rng.normal(0, 5, len(STEPS))) for s in range(seeds)
    ]


# --- per-run metrics ---------------------------------------------------------------------------


def test_jumpstart_and_final_are_first_and_last_evaluation():
    assert jumpstart(np.array([3.0, 5.0, 7.0])) == 3.0
    assert final(np.array([3.0, 5.0, 7.0])) == 7.0


def test_auc_is_the_mean_return_over_the_step_span():
    assert auc(STEPS, STEPS) == pytest.approx(50.0)  # line 0 -> 100 averages 50
    assert auc(STEPS, np.full(len(STEPS), 7.0)) == pytest.approx(7.0)
    # Uneven spacing: still the line y = x from 0 to 100, so still 50.
    assert auc(np.array([0.0, 10.0, 100.0]), np.array([0.0, 10.0, 100.0])) == pytest.approx(50.0)
    # Rise 0 -> 10 over the first step, then flat: trapezoids (5 + 10) over a span of 2.
    assert auc(np.array([0.0, 1.0, 2.0]), np.array([0.0, 10.0, 10.0])) == pytest.approx(7.5)
    assert auc(np.array([5.0]), np.array([4.0])) == 4.0  # one evaluation: its return


def test_learning_auc_leaves_out_the_step_zero_evaluation():
    steps = np.array([0.0, 10.0, 20.0])
    assert learning_auc(steps, np.array([-1000.0, 4.0, 6.0])) == pytest.approx(5.0)
    assert learning_auc(steps, np.array([1000.0, 4.0, 6.0])) == pytest.approx(5.0)
    assert auc(steps, np.array([0.0, 4.0, 6.0])) == pytest.approx(3.5)  # plain auc keeps it
    assert learning_auc(np.array([5.0, 15.0]), np.array([2.0, 4.0])) == pytest.approx(3.0)


def test_iqm_drops_a_quarter_from_each_end():
    assert iqm(np.array([1.0, 2.0, 3.0, 4.0])) == pytest.approx(2.5)
    assert iqm(np.array([1.0, 2.0, 3.0, 4.0, 100.0])) == pytest.approx(3.0)  # outlier ignored
    assert iqm(np.arange(1.0, 9.0)) == pytest.approx(4.5)  # keeps 3, 4, 5, 6
    assert iqm(np.array([1.0, 5.0])) == pytest.approx(3.0)  # too few to trim


def test_iqm_matches_scipys_trimmed_mean():
    from scipy.stats import trim_mean

    values = np.random.default_rng(0).normal(size=13)
    assert iqm(values) == pytest.approx(trim_mean(values, 0.25))


def test_time_to_threshold_interpolates_between_evaluations():
    assert time_to_threshold(STEPS, STEPS, 15.0) == pytest.approx(15.0)
    assert time_to_threshold(STEPS, STEPS, 30.0) == pytest.approx(30.0)  # exactly at an eval
    assert time_to_threshold(STEPS, STEPS + 50, 20.0) == 0.0  # reached at the first evaluation
    # First crossing counts, even if the curve falls back: 0 -> 20 crosses 10 halfway.
    wobbly = np.array([0.0, 20.0, 0.0, 20.0])
    assert time_to_threshold(np.array([0.0, 10.0, 20.0, 30.0]), wobbly, 10.0) == pytest.approx(5.0)


def test_time_to_threshold_is_inf_when_never_reached():
    assert time_to_threshold(STEPS, STEPS, 100.5) == math.inf


def test_median_time_is_inf_when_half_the_seeds_never_reach():
    assert median_time(np.array([10.0, 20.0, math.inf])) == 20.0
    assert median_time(np.array([10.0, math.inf, math.inf])) == math.inf
    assert median_time(np.array([10.0, 20.0, math.inf, math.inf])) == math.inf


def test_transfer_ratio():
    assert transfer_ratio(150.0, 100.0) == pytest.approx(0.5)
    assert transfer_ratio(50.0, 100.0) == pytest.approx(-0.5)
    assert transfer_ratio(-50.0, -100.0) == pytest.approx(0.5)  # less negative is better
    assert math.isnan(transfer_ratio(1.0, 0.0))


def test_probability_of_improvement():
    assert probability_of_improvement(np.array([2.0, 3.0]), np.array([0.0, 1.0])) == 1.0
    assert probability_of_improvement(np.array([0.0, 1.0]), np.array([2.0, 3.0])) == 0.0
    same = np.array([1.0, 4.0, 2.0])
    assert probability_of_improvement(same, same) == 0.5
    # Pairs (1,1) tie, (1,0) win, (2,1) win, (2,0) win: (0.5 + 3) / 4.
    assert probability_of_improvement(np.array([1.0, 2.0]), np.array([1.0, 0.0])) == 0.875


@pytest.mark.skipif(rliable_version() is None, reason="rliable not installed")
def test_probability_of_improvement_matches_rliable():
    from rliable import metrics as rly_metrics

    rng = np.random.default_rng(3)
    x, y = rng.integers(0, 5, 7).astype(float), rng.integers(0, 5, 6).astype(float)
    expected = rly_metrics.probability_of_improvement(x[:, None], y[:, None])
    assert probability_of_improvement(x, y) == pytest.approx(expected)


# --- compare: every metric per arm -------------------------------------------------------------


def test_compare_known_answers_on_lines():
    # Scratch rises 0 -> 100; the transferred arm starts at 50 and rises to 100.
    scratch = [make_run("scratch", s, STEPS) for s in range(3)]
    transfer = [make_run(REF, s, 50 + STEPS / 2) for s in range(3)]
    result = compare({"scratch": scratch, REF: transfer}, reps=100, engine="numpy")

    assert result["task"] == "cheetah_run"
    assert result["threshold"]["value"] == pytest.approx(90.0)  # 90% of scratch's final 100
    s, t = result["arms"]["scratch"], result["arms"][REF]
    assert s["jumpstart"]["value"] == 0.0 and t["jumpstart"]["value"] == 50.0
    assert s["final"]["value"] == 100.0 and t["iqm"]["value"] == 100.0
    # AUC over steps 10..100 (step 0 left out): the mean of lines 10 -> 100 and 55 -> 100
    assert s["auc"]["value"] == pytest.approx(55.0) and t["auc"]["value"] == pytest.approx(77.5)
    assert s["time_to_threshold"]["value"] == pytest.approx(90.0)
    assert t["time_to_threshold"]["value"] == pytest.approx(80.0)  # 50 + x / 2 = 90 at x = 80
    assert t["transfer_ratio"]["value"] == pytest.approx(22.5 / 55)  # (77.5 - 55) / 55
    assert t["probability_of_improvement"]["value"] == 0.5  # same final returns

    # No seed-to-seed spread: every interval collapses onto its value.
    assert t["transfer_ratio"]["ci"] == pytest.approx([22.5 / 55, 22.5 / 55])
    assert "transfer_ratio" not in s and s["runs"] == [str(r.path) for r in scratch]


def test_default_threshold_for_negative_returns_lies_between_start_and_end():
    # Scratch rises -500 -> -400: the threshold is 90% of the way, -410, not 0.9 * -400 = -360
    # (which scratch would never reach).
    scratch = [make_run("scratch", s, -500 + STEPS) for s in range(3)]
    transfer = [make_run(REF, s, -450 + STEPS / 2) for s in range(3)]
    result = compare({"scratch": scratch, REF: transfer}, reps=100, engine="numpy")
    assert result["threshold"]["value"] == pytest.approx(-410.0)
    assert result["arms"]["scratch"]["time_to_threshold"]["value"] == pytest.approx(90.0)
    assert result["arms"][REF]["time_to_threshold"]["value"] == pytest.approx(80.0)


def test_intervals_contain_the_estimate_and_shrink_with_more_seeds():
    # The same spread of seeds (offsets -6, -2, 2, 6 repeated), 4 or 64 of them: the interval
    # should narrow like 1 / sqrt(n), i.e. about 4x.
    spread = np.array([-6.0, -2.0, 2.0, 6.0])
    widths = {}
    for seeds in (4, 64):
        offsets = np.tile(spread, seeds // 4)
        runs = {
            "scratch": [make_run("scratch", s, STEPS + o) for s, o in enumerate(offsets)],
            REF: [make_run(REF, s, 20 + STEPS + o / 2) for s, o in enumerate(offsets)],
        }
        result = compare(runs, reps=500, engine="numpy")
        for arm in runs:
            for name, metric in result["arms"][arm].items():
                if isinstance(metric, dict) and "ci" in metric:
                    low, high = metric["ci"]
                    assert low <= metric["value"] <= high, (seeds, arm, name)
        widths[seeds] = np.diff(result["arms"]["scratch"]["final"]["ci"])[0]
    assert 0 < widths[64] < widths[4] / 2.5


def test_compare_is_deterministic_and_seeded():
    rng = np.random.default_rng(0)
    runs = {"scratch": noisy_runs("scratch", 5, 100, rng), REF: noisy_runs(REF, 5, 120, rng)}
    first = compare(runs, reps=200, seed=1)
    assert dump_json(compare(runs, reps=200, seed=1)) == dump_json(first)
    assert (
        compare(runs, reps=200, seed=2)["arms"][REF]["final"]["ci"]
        != first["arms"][REF]["final"]["ci"]
    )


@pytest.mark.skipif(rliable_version() is None, reason="rliable not installed")
def test_rliable_and_numpy_engines_agree():
    rng = np.random.default_rng(5)
    runs = {"scratch": noisy_runs("scratch", 10, 100, rng), REF: noisy_runs(REF, 10, 110, rng)}
    ours = compare(runs, reps=2000, engine="numpy")["arms"][REF]
    theirs = compare(runs, reps=2000, engine="rliable")["arms"][REF]
    for name in ("iqm", "probability_of_improvement"):
        assert theirs[name]["value"] == pytest.approx(ours[name]["value"])
        width = ours[name]["ci"][1] - ours[name]["ci"][0]
        assert theirs[name]["ci"] == pytest.approx(ours[name]["ci"], abs=0.15 * width)


def test_never_reaching_the_threshold_is_inf_in_strict_json():
    runs = {"scratch": [make_run("scratch", s, STEPS) for s in range(3)]}
    result = compare(runs, threshold=1000.0, reps=50, engine="numpy")
    assert result["arms"]["scratch"]["time_to_threshold"]["value"] == math.inf
    parsed = json.loads(dump_json(result), parse_constant=pytest.fail)
    assert parsed["arms"]["scratch"]["time_to_threshold"] == {"value": "inf", "ci": ["inf", "inf"]}


def test_align_absorbs_small_step_offsets_and_refuses_other_schedules():
    shifted = STEPS.copy()
    shifted[-1] = 97.0  # last evaluation 3 steps early
    runs = {"scratch": [make_run("scratch", 0, STEPS), make_run("scratch", 1, shifted, shifted)]}
    grid, curves = align_curves(runs)
    assert grid.tolist() == STEPS.tolist()  # the lowest scratch seed's steps
    assert curves["scratch"][1, -1] == 97.0  # held at its last evaluation
    assert curves["scratch"][1, 5] == 50.0

    short = STEPS[:6]  # stopped at 50 of 100 steps
    runs["scratch"].append(make_run("scratch", 2, short, short))
    with pytest.raises(UserError, match="evaluation schedule"):
        align_curves(runs)


# --- run folders and the --runs round trip -------------------------------------------------------


def write_comparison(root: Path, seeds: int = 3) -> Path:
    rng = np.random.default_rng(7)
    for seed in range(seeds):
        write_run(root / "scratch" / f"seed_{seed}", "scratch", seed, STEPS + rng.normal(0, 3, 11))
        steps = STEPS.copy()
        steps[-1] -= seed  # same schedule, last eval a few steps off
        write_run(root / "transfer" / f"seed_{seed}", REF, seed, 40 + STEPS / 2, steps)
    return root


def test_load_run_reads_the_folder(tmp_path):
    folder = write_run(tmp_path / "r", REF, 4, STEPS / 2)
    run = load_run(folder)
    assert (run.arm, run.task, run.seed, run.source) == (REF, "cheetah_run", 4, REF)
    assert run.steps.tolist() == STEPS.tolist() and run.returns[-1] == 50.0
    assert run.config["lr"] == 3e-4 and run.path == folder.resolve()
    assert run.checkpoint == f"cheetah_run_{REF}_4@v1"


def test_find_runs_searches_recursively_and_orders_scratch_first(tmp_path):
    root = write_comparison(tmp_path / "runs")
    runs = find_runs([root, root / "scratch" / "seed_0"])  # overlap is counted once
    assert [(r.arm, r.seed) for r in runs] == [("scratch", 0), ("scratch", 1), ("scratch", 2)] + [
        (REF, 0),
        (REF, 1),
        (REF, 2),
    ]
    assert list(group_by_arm(runs)) == ["scratch", REF]


def test_runs_round_trip_gives_identical_reports(tmp_path):
    root = write_comparison(tmp_path / "runs")
    live = build_report([root], tmp_path / "live", reps=200, extra={"commands": ["train ..."]})
    rebuilt = build_report([root], tmp_path / "rebuilt", reps=200)

    text = live["metrics"].read_text()
    assert rebuilt["metrics"].read_text() == text
    assert rebuilt["plot"].read_bytes() == live["plot"].read_bytes()
    metrics = json.loads(text, parse_constant=pytest.fail)  # strict JSON: no NaN / Infinity
    assert metrics["task"] == "cheetah_run" and list(metrics["arms"]) == ["scratch", REF]
    assert len(metrics["arms"][REF]["runs"]) == 3
    assert set(metrics["arms"][REF]) >= {"transfer_ratio", "probability_of_improvement", "auc"}
    assert all(set(m) == {"value", "ci"} for m in [metrics["arms"]["scratch"]["iqm"]])

    page = live["html"].read_text()
    assert "http://" not in page and "https://" not in page and "<link" not in page
    encoded = page.split('src="data:image/png;base64,')[1].split('"')[0]
    assert base64.b64decode(encoded) == live["plot"].read_bytes()
    assert live["plot"].read_bytes().startswith(b"\x89PNG")

    markdown = live["markdown"].read_text()
    assert "![" in markdown and "curves.png" in markdown and "train ..." in markdown
    assert "compare-transfer --runs" in markdown and REF in markdown
    assert "cheetah_run_scratch_0@v1" in markdown  # each run's saved checkpoint
    copied = live["configs"] / REF / "seed_2"
    assert (copied / "config.yaml").read_text() == "seed: 2\nlr: 0.0003\n"
    assert json.loads((copied / "run.json").read_text())["provenance"] == {"git": "abc123"}
    assert json.loads(live["reproduce"].read_text())["commands"] == ["train ..."]


def test_report_inside_the_runs_folder_is_not_read_back_as_runs(tmp_path):
    root = write_comparison(tmp_path / "runs")
    first = build_report([root], root / "report", reps=100, engine="numpy")
    second = build_report([root], root / "report", reps=100, engine="numpy")
    assert first["metrics"].read_text() == second["metrics"].read_text()


@pytest.mark.parametrize(
    ("breakage", "message"),
    [
        ("missing", "run folder not found"),
        ("empty_dir", "no run folders"),
        ("no_evals", "has no evaluations"),
        ("mixed_tasks", "different tasks"),
        ("no_scratch", "no 'scratch' arm"),
        ("bad_json", "cannot read"),
        ("duplicate", "two runs of arm scratch seed 0"),
        ("steps_backwards", "env_steps must increase"),
    ],
)
def test_bad_run_folders_raise_one_line_user_errors(tmp_path, breakage, message):
    root = tmp_path / "runs"
    write_run(root / "a", "scratch", 0, STEPS)
    target = [root]
    if breakage == "missing":
        target = [tmp_path / "nowhere"]
    elif breakage == "empty_dir":
        (tmp_path / "empty").mkdir()
        target = [tmp_path / "empty"]
    elif breakage == "no_evals":
        (root / "a" / "eval.csv").write_text("env_steps,return_mean,return_std,episodes\n")
    elif breakage == "mixed_tasks":
        write_run(root / "b", "scratch", 1, STEPS, task="walker_walk")
    elif breakage == "no_scratch":
        (root / "a" / "run.json").write_text(json.dumps({"task": "t", "seed": 0, "arm": REF}))
    elif breakage == "bad_json":
        (root / "a" / "run.json").write_text("{not json")
    elif breakage == "duplicate":
        write_run(root / "b", "scratch", 0, STEPS)
    elif breakage == "steps_backwards":
        (root / "a" / "eval.csv").write_text("env_steps,return_mean\n10,1\n5,2\n")
    with pytest.raises(UserError, match=message) as error:
        build_report(target, tmp_path / "out", reps=10, engine="numpy")
    assert "\n" not in str(error.value)


def test_without_rliable_the_numpy_bootstrap_is_used(monkeypatch):
    import skilltransfer.report.comparison as comparison_module

    monkeypatch.setattr(comparison_module, "rliable_version", lambda: None)
    runs = {"scratch": [make_run("scratch", s, STEPS + s) for s in range(3)]}
    assert compare(runs, reps=50)["bootstrap"]["engine"] == "numpy"
    with pytest.raises(UserError, match="rliable does not import"):
        compare(runs, reps=50, engine="rliable")


# --- roles, comparisons and one code revision per report -----------------------------------------

CLEAN = {"git": {"revision": "a" * 40, "dirty": False, "diff_sha256": "0" * 64}}


def write_roles(root: Path, final_returns: bool = True, **recorded) -> Path:
    """Three seeds each of scratch, a transferred arm, its frozen skill and a control, whose
    final evaluations differ by known amounts: transferred - scratch = +1, +2, +3 per seed."""
    arms = {
        "scratch": ("scratch", None, 0.0),
        REF: ("transferred", REF, 0.0),
        f"frozen:{REF}": ("frozen", REF, 0.0),
        "uni@v1": ("control", "uni@v1", 0.0),
    }
    for arm, (role, source, _) in arms.items():
        for seed in range(3):
            level = {"scratch": 10, "transferred": 11 + seed, "frozen": 5, "control": 10}[role]
            curve = STEPS / 100 * level
            extra = {"role": role, "source": source, "provenance": CLEAN, **recorded}
            if final_returns:
                extra["final_returns"] = [level + 0.5, level - 0.5] * 5  # 10 episodes, mean level
            write_run(root / arm.replace(":", "_") / f"s{seed}", arm, seed, curve, **extra)
    return root


def test_roles_comparisons_and_the_metrics_contract(tmp_path):
    paths = build_report([write_roles(tmp_path / "runs")], tmp_path / "out", reps=200)
    metrics = json.loads(paths["metrics"].read_text())
    arms = metrics["arms"]
    assert {arm: entry["role"] for arm, entry in arms.items()} == {
        "scratch": "scratch",
        REF: "transferred",
        f"frozen:{REF}": "frozen",
        "uni@v1": "control",
    }
    final = arms[REF]["final"]
    assert final["mean"] == final["value"] == pytest.approx(12.0)  # final evaluations 11, 12, 13
    assert final["median"] == pytest.approx(12.0) and final["sd"] == pytest.approx(1.0)  # ddof=1
    assert final["iqm"] == pytest.approx(12.0) and len(final["ci"]) == len(final["iqm_ci"]) == 2
    assert metrics["final_basis"] == "final evaluation (10 episodes per run)"
    # transferred against scratch, its frozen skill and the control; never control vs scratch
    pairs = [(c["a"], c["b"], c["metric"]) for c in metrics["comparisons"]]
    assert pairs == [
        (a, b, metric)
        for a, b in [(REF, "scratch"), (REF, f"frozen:{REF}"), (REF, "uni@v1")]
        for metric in ("final", "auc")
    ]
    keys = {"a", "b", "metric", "difference", "ci", "p", "p_holm", "n_a", "n_b"}
    assert all(keys <= set(c) for c in metrics["comparisons"])
    vs_scratch = metrics["comparisons"][0]
    # per-seed differences +1, +2, +3: paired sign-flip p = 2/8; Holm over 6 tests
    assert vs_scratch["paired"] and vs_scratch["difference"] == pytest.approx(2.0)
    assert vs_scratch["p"] == pytest.approx(0.25) and vs_scratch["n_a"] == 3
    # Holm's smallest p is multiplied by the number of comparisons
    raw = [c["p"] for c in metrics["comparisons"]]
    adjusted = [c["p_holm"] for c in metrics["comparisons"]]
    assert min(adjusted) == pytest.approx(min(1.0, 6 * min(raw)))
    assert all(q >= p for p, q in zip(raw, adjusted, strict=True))
    # fine-tune gain: AUC (steps 10..100) of lines to 11+s against lines to 5
    gain = arms[REF]["fine_tune_gain"]
    assert gain["frozen"] == f"frozen:{REF}" and gain["value"] == pytest.approx(0.55 * 7)
    markdown = paths["markdown"].read_text()
    assert "## Comparisons" in markdown and "ddof=1" in markdown and "(frozen, n=3)" in markdown
    assert "p (Holm)" in paths["html"].read_text()


def test_final_falls_back_to_the_curve_when_a_run_has_no_final_evaluation(tmp_path):
    root = write_roles(tmp_path / "runs")
    (root / "scratch" / "s0" / "final_eval.json").unlink()
    metrics = json.loads(build_report([root], tmp_path / "out", reps=50)["metrics"].read_text())
    assert metrics["final_basis"].startswith("last evaluation of the curve")
    assert metrics["arms"][REF]["final"]["mean"] == pytest.approx(12.0)  # last point 11, 12, 13
    assert "last evaluation of the curve" in (tmp_path / "out" / "report.md").read_text()


def test_unpaired_seed_sets_use_the_two_sample_test(tmp_path):
    root = tmp_path / "runs"
    for seed, level in [(0, 1.0), (1, 2.0), (2, 3.0)]:
        write_run(root / f"s{seed}", "scratch", seed, STEPS * 0 + level, provenance=CLEAN)
    for seed, level in [(5, 4.0), (6, 5.0), (7, 6.0)]:
        write_run(root / f"t{seed}", REF, seed, STEPS * 0 + level, provenance=CLEAN)
    metrics = json.loads(build_report([root], tmp_path / "out", reps=50)["metrics"].read_text())
    final = metrics["comparisons"][0]
    assert not final["paired"] and final["p"] == pytest.approx(2 / 20)  # 20 splits of 6 into 3+3
    assert final["difference"] == pytest.approx(3.0)


@pytest.mark.parametrize(
    ("provenance", "found"),
    [
        ({"git": {"revision": "b" * 40, "dirty": False}}, "aaaaaaaaaaaa (9 runs), bbbbbbbbbbbb"),
        ({"git": {"revision": "a" * 40, "dirty": True, "diff_sha256": "f" * 64}}, "+modified:ff"),
    ],
)
def test_runs_of_another_revision_or_a_modified_tree_are_refused(tmp_path, provenance, found):
    root = write_roles(tmp_path / "runs")
    for path in (root / "uni@v1").glob("*/run.json"):  # the control ran other code
        path.write_text(json.dumps({**json.loads(path.read_text()), "provenance": provenance}))
    with pytest.raises(UserError, match="allow_mixed=true") as error:
        build_report([root], tmp_path / "out", reps=50)
    assert found in str(error.value) and "\n" not in str(error.value)
    assert not (tmp_path / "out").exists()  # refused before anything is written

    paths = build_report([root], tmp_path / "out", reps=50, allow_mixed=True)
    assert json.loads(paths["metrics"].read_text())["code"]["mixed"] is True
    assert "> **Warning:** allow_mixed=true" in paths["markdown"].read_text()


def test_one_clean_revision_needs_no_flag(tmp_path):
    paths = build_report([write_roles(tmp_path / "runs")], tmp_path / "out", reps=50)
    code = json.loads(paths["metrics"].read_text())["code"]
    assert code == {"states": {"aaaaaaaaaaaa": 12}, "mixed": False}
    assert "allow_mixed" not in paths["markdown"].read_text()


def test_reading_notes_name_a_jumpstart_gain_and_a_ratio_over_a_near_zero_baseline():
    from skilltransfer.report.sections import reading_notes

    # learning from 0 to 100 against a skill that starts at 90: a gain that is all jumpstart
    scratch = [make_run("scratch", s, STEPS) for s in range(3)]
    skilled = [make_run(REF, s, 90 + STEPS / 10) for s in range(3)]
    notes = reading_notes(compare({"scratch": scratch, REF: skilled}, reps=50, engine="numpy"))
    assert len(notes) == 1 and "before any update" in notes[0]
    # scratch's AUC near zero (it falls below zero and back): the ratio's quotient is noise
    flat = [make_run("scratch", s, np.sin(STEPS / 100 * 2 * np.pi)) for s in range(3)]
    rising = [make_run(REF, s, STEPS) for s in range(3)]
    notes = reading_notes(compare({"scratch": flat, REF: rising}, reps=50, engine="numpy"))
    assert len(notes) == 1 and "near zero" in notes[0]
    # an ordinary comparison gets no note
    learning = [make_run(REF, s, 20 + STEPS) for s in range(3)]
    plain = compare({"scratch": scratch, REF: learning}, reps=50, engine="numpy")
    assert reading_notes(plain) == []


def test_arms_are_named_for_what_was_done_to_them():
    """A frozen arm is the skill with no update: never called 'fine-tuned'."""
    assert arm_label("scratch") == "trained from scratch"
    assert arm_label("skill@v2") == "fine-tuned from skill@v2"
    assert arm_label("frozen:skill@v2") == "skill@v2 frozen (no updates)"

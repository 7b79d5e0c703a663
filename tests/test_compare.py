"""compare-transfer: a real (tiny) sweep through Hydra's launcher, and the --runs round trip."""

import json
import shutil
import sys

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from skilltransfer.cli import main
from skilltransfer.config import CONF_DIR
from skilltransfer.workflows.compare import prefixed_stderr

TINY = [
    "steps=100",
    "train.min_replay=40",
    "eval.interval=50",
    "eval.episodes=1",
    "train.log_interval=50",
    "final_episodes=3",
    # tests run from whatever state the checkout is in; the refusal itself is tested below
    "allow_mixed=true",
]


@pytest.mark.slow  # ~30 s; the control test runs a sweep in the default suite
def test_compare_transfer_sweep_report_and_rebuild(pretrained, capfd):
    argv = [
        "compare-transfer",
        "--from",
        "base",
        "task=multigoal_single",
        "seeds=2",
        "jobs=2",
        "hydra.run.dir=cmp",
        *TINY,
    ]
    assert main(argv) == 0
    cmp = pretrained / "cmp"
    for name in ("report.md", "report.html", "curves.png", "metrics.json", "config.yaml"):
        assert (cmp / name).is_file(), name
    metrics = json.loads((cmp / "metrics.json").read_text())
    assert metrics["task"] == "multigoal_single"
    # with a scratch arm and a --from, the frozen skill is an arm of its own by default
    roles = {arm: entry["role"] for arm, entry in metrics["arms"].items()}
    assert roles == {"scratch": "scratch", "base@v1": "transferred", "frozen:base@v1": "frozen"}
    for arm in metrics["arms"].values():
        assert len(arm["runs"]) == 2
        for key in ("jumpstart", "auc", "iqm", "time_to_threshold"):
            assert set(arm[key]) == {"value", "ci"}
        assert {"mean", "sd", "median", "iqm", "ci", "basis"} <= set(arm["final"])
    assert metrics["final_basis"] == "final evaluation (3 episodes per run)"
    assert "transfer_ratio" in metrics["arms"]["base@v1"]
    assert "fine_tune_gain" in metrics["arms"]["base@v1"]
    assert [(c["a"], c["b"]) for c in metrics["comparisons"]] == [
        ("base@v1", "scratch"),
        ("base@v1", "scratch"),
        ("base@v1", "frozen:base@v1"),
        ("base@v1", "frozen:base@v1"),
    ]
    # every run used the same budget and evaluation schedule
    runs = [json.loads(p.read_text()) for p in sorted((cmp / "runs").glob("*/run.json"))]
    assert sorted((r["arm"], r["seed"]) for r in runs) == [
        ("base@v1", 0),
        ("base@v1", 1),
        ("frozen:base@v1", 0),
        ("frozen:base@v1", 1),
        ("scratch", 0),
        ("scratch", 1),
    ]
    schedules = {tuple(e["env_steps"] for e in r["eval_returns"]) for r in runs}
    assert schedules == {(0, 50, 100)}
    assert {r["config"]["agent"]["reward_scale"] for r in runs} == {0.1}
    assert len(list((cmp / "runs").glob("*/final_eval.json"))) == 6
    for path in (cmp / "runs").glob("*/final_eval.json"):
        final_eval = json.loads(path.read_text())
        assert final_eval["episodes"] == 3 and final_eval["env_steps"] == 100

    # The frozen skill never changes: on a deterministic evaluation every point of one seed
    # is the same policy on the same environment stream as the transferred run's step 0.
    frozen = {r["seed"]: r for r in runs if r["role"] == "frozen"}
    tuned = {r["seed"]: r for r in runs if r["role"] == "transferred"}
    for seed, run in frozen.items():
        assert "checkpoint" not in run and run["source"] == "base@v1"
        assert (
            run["eval_returns"][0]["return_mean"] == tuned[seed]["eval_returns"][0]["return_mean"]
        )

    # checkpoints named by arm and seed; parallel runs' lines labelled with both
    assert sorted(r["checkpoint"] for r in runs if r["role"] != "frozen") == [
        "multigoal_single-from-base-seed0@v1",
        "multigoal_single-from-base-seed1@v1",
        "multigoal_single-scratch-seed0@v1",
        "multigoal_single-scratch-seed1@v1",
    ]
    err = capfd.readouterr().err
    evals = [line for line in err.splitlines() if "eval at step" in line]
    assert len(evals) == 18 and all(line.startswith("[") for line in evals), evals
    assert any(line.startswith("[from base@v1 seed 1] eval at step 100") for line in evals)
    assert any(line.startswith("[frozen base@v1 seed 0] eval at step 50") for line in evals)
    assert "warning: only 2 seeds" in err  # too few seeds for trustworthy intervals, in words
    assert "> **Warning:** only 2 seeds" in (cmp / "report.md").read_text()

    # Rebuilt from the runs alone: the same numbers, in a new folder; the original report and
    # its reproduce commands stay as they were, and the new one records both commands.
    live = {p.name: p.read_bytes() for p in cmp.iterdir() if p.is_file()}
    assert main(["compare-transfer", "--runs", str(cmp / "runs"), "allow_mixed=true"]) == 0
    assert {p.name: p.read_bytes() for p in cmp.iterdir() if p.is_file()} == live
    [rebuilt] = cmp.glob("rebuilt_*")
    assert (rebuilt / "metrics.json").read_bytes() == live["metrics.json"]
    commands = json.loads((rebuilt / "reproduce.json").read_text())["commands"]
    assert commands == [*json.loads(live["reproduce.json"])["commands"], commands[-1]]
    assert commands[-1].startswith("skilltransfer compare-transfer --runs ")
    # hydra.run.dir is honoured, and never an existing report's folder
    again = ["hydra.run.dir=again", "allow_mixed=true"]
    assert main(["compare-transfer", "--runs", str(cmp / "runs"), *again]) == 0
    assert (pretrained / "again" / "metrics.json").read_bytes() == live["metrics.json"]
    assert main(["compare-transfer", "--runs", str(cmp / "runs"), f"out={cmp}"]) == 2
    assert "already in use" in capfd.readouterr().err
    assert {p.name: p.read_bytes() for p in cmp.iterdir() if p.is_file()} == live


@pytest.mark.slow  # two sweeps of training (~25 s); the rebuild is tested in the default suite
def test_a_variant_arm_joins_an_earlier_comparison(pretrained, capsys):
    """scratch=false runs only the transferred arm, named by its variant; --runs combines it
    with an earlier comparison whose scratch seeds are reused, not rerun."""
    common = ["compare-transfer", "--from", "base", "task=multigoal_single", "seeds=1", *TINY]
    assert main([*common, "hydra.run.dir=plain"]) == 0
    assert main([*common, "scratch=false", "q_recentre=true", "hydra.run.dir=variant"]) == 0
    assert "no report" in capsys.readouterr().out
    variant = pretrained / "variant"
    [run] = [json.loads(p.read_text()) for p in (variant / "runs").glob("*/run.json")]
    assert run["arm"] == "base@v1+q_recentre" and run["source"] == "base@v1"
    assert run["checkpoint"] == "multigoal_single-from-base-q_recentre-seed0@v1"
    assert not (variant / "metrics.json").exists()
    both = ["compare-transfer", "--runs", str(pretrained / "plain" / "runs"), str(variant / "runs")]
    assert main([*both, "out=combined", "allow_mixed=true"]) == 0
    metrics = json.loads((pretrained / "combined" / "metrics.json").read_text())
    # scratch=false ran no second frozen arm: the first comparison's serves both variants
    assert set(metrics["arms"]) == {"scratch", "base@v1", "base@v1+q_recentre", "frozen:base@v1"}
    pairs = {(c["a"], c["b"]) for c in metrics["comparisons"]}
    assert ("base@v1+q_recentre", "frozen:base@v1") in pairs


def test_an_agent_setting_away_from_the_skill_names_its_own_arm(pretrained):
    """Fine-tuned at another temperature than the skill was trained with, the arm is not the
    plain arm of that skill: joined with --runs, the two must not be pooled."""
    argv = ["compare-transfer", "--from", "base", "task=multigoal_single", "seeds=1", *TINY]
    assert (
        main([*argv, "scratch=false", "frozen=false", "agent.alpha=0.5", "hydra.run.dir=hot"]) == 0
    )
    [run] = [json.loads(p.read_text()) for p in (pretrained / "hot" / "runs").glob("*/run.json")]
    assert run["arm"] == "base@v1+alpha=0.5" and run["source"] == "base@v1"
    assert run["checkpoint"] == "multigoal_single-from-base-alpha0.5-seed0@v1"


def test_the_scratch_arm_runs_alone_before_the_skill_exists(pretrained, capsys):
    """Without --from only the scratch seeds run (no report yet); a later scratch=false run of
    the transferred arm joins them with --runs."""
    common = ["compare-transfer", "task=multigoal_single", "seeds=1", *TINY]
    assert main([*common, "hydra.run.dir=early"]) == 0
    assert "no transferred arm (no --from), so no report" in capsys.readouterr().out
    early = pretrained / "early"
    [run] = [json.loads(p.read_text()) for p in (early / "runs").glob("*/run.json")]
    assert run["arm"] == "scratch" and not (early / "metrics.json").exists()
    assert main([*common, "--from", "base", "scratch=false", "hydra.run.dir=late"]) == 0
    both = ["compare-transfer", "--runs", str(early / "runs"), str(pretrained / "late" / "runs")]
    assert main([*both, "out=combined", "allow_mixed=true"]) == 0
    metrics = json.loads((pretrained / "combined" / "metrics.json").read_text())
    assert set(metrics["arms"]) == {"scratch", "base@v1"}
    # the joined report keeps both sweeps' commands, and its own rebuild names both folders
    reproduce = json.loads((pretrained / "combined" / "reproduce.json").read_text())
    early_command, late_command, joined = reproduce["commands"]
    assert "--from" not in early_command and "--from base scratch=false" in late_command
    assert joined.startswith("skilltransfer compare-transfer --runs ")
    assert reproduce["rebuild"] == f"skilltransfer compare-transfer --runs {both[2]} {both[3]}"
    assert len(reproduce["sweeps"]) == 2


def test_a_source_given_by_path_is_labelled_by_name_and_digest(pretrained):
    """A folder outside the registry keeps its absolute path as the lineage (loadable), but
    its arm, which reports group and print by, is NAME@vN#<weights digest>, not a path."""
    folder = pretrained / "shipped" / "base" / "v1"
    shutil.copytree(pretrained / "checkpoints" / "base" / "v1", folder)
    digest = json.loads((folder / "metadata.json").read_text())["files"]["weights.safetensors"]
    argv = ["compare-transfer", "--from", "./shipped/base/v1", "task=multigoal_single"]
    assert main([*argv, "seeds=1", "scratch=false", "hydra.run.dir=bypath", *TINY]) == 0
    [run] = [json.loads(p.read_text()) for p in (pretrained / "bypath" / "runs").glob("*/run.json")]
    assert run["arm"] == f"base@v1#{digest[:8]}"
    assert run["source"] == str(folder.resolve())
    assert run["checkpoint"] == "multigoal_single-from-base-seed0@v1"


def test_a_source_path_that_hydra_would_parse_is_trained_from_as_checked(pretrained, monkeypatch):
    """A folder named with `${oc.env:...}`, a comma and quotes is what trains, not what Hydra
    would make of its name: arms reach the runs by index, with the digest checked again."""
    monkeypatch.setenv("ELSEWHERE", "other")
    odd = pretrained / "odd ${oc.env:ELSEWHERE},x'y" / "base" / "v1"
    shutil.copytree(pretrained / "checkpoints" / "base" / "v1", odd)
    decoy = pretrained / "odd other,x'y" / "base" / "v1"  # where interpolation would lead
    shutil.copytree(pretrained / "checkpoints" / "base" / "v1", decoy)
    meta = json.loads((decoy / "metadata.json").read_text())
    argv = ["compare-transfer", "--from", str(odd), "task=multigoal_single", "seeds=1"]
    assert main([*argv, "scratch=false", "frozen=true", "hydra.run.dir=odd", *TINY]) == 0
    runs = [json.loads(p.read_text()) for p in (pretrained / "odd" / "runs").glob("*/run.json")]
    assert sorted(r["source"] for r in runs) == [str(odd.resolve())] * 2  # trained and frozen
    assert json.loads((decoy / "metadata.json").read_text()) == meta  # never touched
    arms = json.loads((pretrained / "odd" / "runs" / "arms.json").read_text())
    assert [a["weights_sha256"] for a in arms] == [meta["files"]["weights.safetensors"]] * 2


def test_compare_transfer_user_errors(pretrained, capsys):
    assert main(["compare-transfer", "task=multigoal", "scratch=false"]) == 2
    assert "scratch=false needs at least one --from" in capsys.readouterr().err
    assert main(["compare-transfer", "--from", "base", "task=cheetah_run"]) == 2
    assert "base@v1 is a multigoal skill" in capsys.readouterr().err
    assert main(["compare-transfer", "--runs", str(pretrained / "nowhere")]) == 2
    assert "nowhere" in capsys.readouterr().err
    # a plain pretrain folder is no comparison: refused, nothing written into it
    assert main(["compare-transfer", "--runs", str(pretrained / "pre")]) == 2
    assert "is not a compare-transfer run" in capsys.readouterr().err
    assert not (pretrained / "pre" / "report.md").exists()


def test_a_control_skill_is_reported_as_a_control(pretrained):
    """controls=[REF] fine-tunes REF like a --from, but its arm is a baseline of the comparison
    (role control), never a treatment; frozen=false leaves out the frozen arm."""
    assert main(["pretrain", "task=multigoal", "name=uni", "hydra.run.dir=pre2", *TINY[:4]]) == 0
    argv = ["compare-transfer", "--from", "base", "controls=[base]", "task=multigoal_single"]
    assert main([*argv, "seeds=1", "hydra.run.dir=twice", *TINY]) == 2  # two roles: refused
    assert not (pretrained / "twice").exists()
    argv = ["compare-transfer", "--from", "base", "controls=[uni]", "task=multigoal_single"]
    # an absolute registry: parallel workers reused from an earlier test keep that test's cwd
    registry = f"registry={pretrained / 'checkpoints'}"
    assert main([*argv, "seeds=1", "frozen=false", "hydra.run.dir=ctl", registry, *TINY]) == 0
    for name in ("report.md", "report.html", "curves.png", "metrics.json", "config.yaml"):
        assert (pretrained / "ctl" / name).is_file(), name
    metrics = json.loads((pretrained / "ctl" / "metrics.json").read_text())
    roles = {arm: entry["role"] for arm, entry in metrics["arms"].items()}
    assert roles == {"scratch": "scratch", "base@v1": "transferred", "uni@v1": "control"}
    assert {(c["a"], c["b"]) for c in metrics["comparisons"]} == {
        ("base@v1", "scratch"),
        ("base@v1", "uni@v1"),
    }


def test_a_modified_checkout_is_refused_before_any_run(pretrained, capsys, monkeypatch):
    import skilltransfer.workflows.compare as compare_module

    dirty = {"git": {"revision": "c" * 40, "dirty": True, "diff_sha256": "d" * 64}}
    monkeypatch.setattr(compare_module, "provenance", lambda: dirty)
    argv = ["compare-transfer", "--from", "base", "task=multigoal_single", "seeds=1"]
    tiny = [o for o in TINY if not o.startswith("allow_mixed")]
    assert main([*argv, "hydra.run.dir=dirty", *tiny]) == 2
    err = capsys.readouterr().err
    assert "cccccccccccc+modified:dddddddddddd" in err and "allow_mixed=true" in err
    assert len(err.strip().splitlines()) == 1 and not (pretrained / "dirty" / "runs").exists()


@pytest.mark.slow  # ~15 s of training; the modified-checkout refusal stays in the default suite
def test_finished_runs_of_two_revisions_join_only_when_allowed(pretrained, capsys):
    argv = ["compare-transfer", "--from", "base", "task=multigoal_single", "seeds=1"]
    assert main([*argv, "hydra.run.dir=mixed", *TINY]) == 0
    runs = pretrained / "mixed" / "runs"
    for revision, path in zip("ef", sorted(runs.glob("*/run.json")), strict=False):
        info = json.loads(path.read_text())
        info["provenance"]["git"] = {"revision": revision * 40, "dirty": False}
        path.write_text(json.dumps(info))
    capsys.readouterr()
    assert main(["compare-transfer", "--runs", str(runs)]) == 2
    err = capsys.readouterr().err
    assert "eeeeeeeeeeee (1 runs)" in err and "ffffffffffff (1 runs)" in err
    assert len(err.strip().splitlines()) == 1
    assert main(["compare-transfer", "--runs", str(runs), "out=joined", "allow_mixed=true"]) == 0
    assert "allow_mixed=true" in (pretrained / "joined" / "report.md").read_text()


def test_parallel_runs_label_their_lines(capsys):
    with prefixed_stderr("[scratch seed 1] "):
        print("eval at step 0", file=sys.stderr)
        sys.stderr.write("a\nb")
        sys.stderr.write("c\n")
        assert not sys.stderr.isatty()  # plain lines, no progress bars
    print("after", file=sys.stderr)
    assert capsys.readouterr().err == (
        "[scratch seed 1] eval at step 0\n[scratch seed 1] a\n[scratch seed 1] bc\nafter\n"
    )


def test_slurm_launcher_config_composes():
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(
            "compare_job", ["task=multigoal", "hydra/launcher=slurm"], return_hydra_config=True
        )
    assert cfg.hydra.launcher._target_.endswith("SlurmLauncher")
    assert cfg.hydra.launcher.cpus_per_task == 2

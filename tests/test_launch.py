"""`pretrain --multirun`: one pretrain through a Hydra launcher (the same `hydra/launcher=slurm`
compare-transfer takes); composed with the SLURM launcher, and run with Hydra's basic one."""

import json

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from skilltransfer.cli import main
from skilltransfer.config import CONF_DIR

TINY = ["steps=100", "train.min_replay=40", "eval.interval=50", "eval.episodes=1"]
TINY += ["agent.hidden=[16,16]", "threads=1"]


def test_pretrain_job_composes_with_the_slurm_launcher():
    GlobalHydra.instance().clear()
    overrides = ["task=walker_walk", "hydra/launcher=slurm", "hydra.launcher.partition=gpu"]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("pretrain_job", overrides, return_hydra_config=True)
    GlobalHydra.instance().clear()
    assert cfg.hydra.launcher._target_.endswith("SlurmLauncher")
    assert cfg.hydra.launcher.partition == "gpu" and cfg.hydra.launcher.cpus_per_task == 2
    assert cfg.task == "walker_walk" and cfg.hydra.output_subdir is None


def test_pretrain_multirun_runs_one_job_in_the_folder(workdir, capsys):
    argv = ["pretrain", "--multirun", "task=multigoal", "name=launched", "hydra.run.dir=out"]
    assert main([*argv, *TINY]) == 0
    out, err = capsys.readouterr()
    assert f"one run of multigoal in {workdir / 'out' / '0'}" in out
    run = json.loads((workdir / "out" / "0" / "run.json").read_text())
    assert run["checkpoint"] == "launched@v1" and run["config"]["steps"] == 100
    assert (workdir / "out" / "multirun.yaml").exists()  # the launcher's record, beside the run
    assert "saved launched@v1" in err


def test_pretrain_multirun_refuses_sweeps_and_bad_keys_before_launching(workdir, capsys):
    assert main(["pretrain", "--multirun", "task=multigoal", "seed=0,1"]) == 2
    assert "sends one run; seed=0,1 asks for several" in capsys.readouterr().err
    assert main(["pretrain", "-m", "hydra/launcher=slurm", "stepz=5"]) == 2
    assert "unknown config key 'stepz'" in capsys.readouterr().err
    assert not (workdir / "runs").exists()  # nothing launched, no folder made

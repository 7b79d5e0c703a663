"""Hydra's launchers, in-process: what `--multirun` does for a Hydra app, for our apps.

compare-transfer sends its sweep through here (`conf/compare_job.yaml`) and
`pretrain --multirun` its one run (`conf/pretrain_job.yaml`), so `hydra/launcher=slurm`
(`conf/hydra/launcher/slurm.yaml`, submitit) reaches a cluster from either.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hydra._internal.hydra import Hydra
from hydra._internal.utils import create_config_search_path
from hydra.core.global_hydra import GlobalHydra

from skilltransfer.config import CONF_DIR


def multirun(config_name: str, task_function: Callable[[Any], Any], overrides: list[str]) -> list:
    """Run `task_function` on every job of the sweep `overrides` of app `config_name`, through
    the launcher the overrides choose; the jobs' results (hydra.core.utils.JobReturn)."""
    GlobalHydra.instance().clear()
    hydra = Hydra.create_main_hydra2(
        task_name=config_name, config_search_path=create_config_search_path(str(CONF_DIR))
    )
    try:
        returns = hydra.multirun(
            config_name=config_name, task_function=task_function, overrides=overrides
        )
    finally:
        GlobalHydra.instance().clear()
    return [job for batch in returns for job in batch]

"""The SQL agent: `make_agent` builds the implementation that `agent.impl` asks for.

* `reference` (`skilltransfer.agent.sql`): autograd and torch.optim, the spec; every feature.
* `fast` (`skilltransfer.agent.fast`): the same update with hand-written gradients, CPU only
  (every option of the reference: double Q, both SVGD spaces, the fine-tuning schedule).
* `auto`: fast where it supports the configuration, else reference.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from skilltransfer.agent.config import IMPLS, SQLConfig

if TYPE_CHECKING:  # torch is imported where an agent is made: `--help` and config errors need
    import torch  # only SQLConfig, and should not wait seconds for torch

__all__ = ["SQLConfig", "make_agent", "resolve_impl"]


def resolve_impl(config: SQLConfig, device: str | torch.device = "cpu") -> tuple[str, str]:
    """(implementation, why) for `config` on `device`; ValueError for impossible asks."""
    import torch

    from skilltransfer.agent.common import check_config
    from skilltransfer.agent.fast.agent import supports

    check_config(config)
    if config.impl not in IMPLS:
        raise ValueError(f"agent.impl={config.impl}: valid are {', '.join(IMPLS)}")
    missing = supports(config, torch.device(device))
    if config.impl == "fast" and missing:
        raise ValueError(f"agent.impl=fast does not support {missing}; use reference or auto")
    if config.impl != "auto":
        return config.impl, "asked for"
    if missing:
        return "reference", f"auto: the fast path lacks {missing}"
    return "fast", "auto: the fast path supports this configuration"


def make_agent(
    obs_dim: int,
    act_dim: int,
    config: SQLConfig,
    seed: int = 0,
    device: str | torch.device = "cpu",
):
    """The agent of `config.impl` (see `resolve_impl`); both share one interface."""
    impl, _ = resolve_impl(config, device)
    if impl == "fast":
        from skilltransfer.agent.fast.agent import FastSQLAgent

        return FastSQLAgent(obs_dim, act_dim, config, seed, device)
    from skilltransfer.agent.sql import SQLAgent

    return SQLAgent(obs_dim, act_dim, config, seed, device)

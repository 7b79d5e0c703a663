"""The SQL agent's hyperparameters: one dataclass, read by both implementations.

Defaults are the authors' MuJoCo settings (../shared/design/sql-reference.md) except where
conf/agent/sql.yaml and conf/task_defaults/ record a measured reason to differ; the Hydra
config is built from this class (`skilltransfer.schema`), so there is one set of defaults.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

IMPLS = ("auto", "reference", "fast")
SVGD_SPACES = ("action", "pretanh")


@dataclass
class SQLConfig:
    """Soft Q-Learning hyperparameters (see `skilltransfer.agent.sql` for the equations)."""

    impl: str = "auto"  # reference (autograd, the spec) | fast (hand-written, CPU) | auto
    hidden: list[int] = field(default_factory=lambda: [128, 128])
    q_lr: float = 3e-4
    sampler_lr: float = 3e-4
    gamma: float = 0.99
    alpha: float = 1.0  # temperature of pi(a|s) ~ exp(Q(s, a) / alpha)
    reward_scale: float = 30.0  # the authors' code has no alpha: reward_scale plays 1 / alpha
    batch_size: int = 128
    value_particles: int = 16  # K: uniform samples for the soft value
    svgd_particles: int = 16  # M: sampler particles per state, fixed + updated
    kernel_update_ratio: float = 0.5  # fraction of the M particles that are "fixed"
    target_update_interval: int = 1000  # hard copy every N updates (used when tau == 0)
    tau: float = 0.0  # Polyak rate per update; > 0 replaces the hard copy
    svgd_space: str = "action"  # action: SVGD on the box | pretanh: on u, a = tanh(u)
    double_q: bool = False  # clipped double Q: min of two Q networks in the target and SVGD
    # Fine-tuning schedule (Haarnoja et al. 2017, 5.3): over the first `anneal_updates`
    # updates alpha goes log-linearly to `alpha_final` and the fixed SVGD particles linearly
    # down to 1. 0 = no schedule.
    anneal_updates: int = 0
    alpha_final: float = 1e-3

    @classmethod
    def from_dict(cls, values: dict) -> SQLConfig:
        """From a saved or composed config; unknown keys are an error, not silently dropped."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown agent keys {unknown}; valid: {sorted(known)}")
        return cls(**values)

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def num_fixed(self) -> int:
        """Fixed SVGD particles at the start (before any schedule)."""
        return max(1, int(round(self.svgd_particles * self.kernel_update_ratio)))

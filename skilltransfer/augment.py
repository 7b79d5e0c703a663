"""Rotation augmentation of sampled transitions (`train.augment_rotation`).

A task whose reward and dynamics are the same under any rotation of the floor about the start
(quadruped_walk_away: the reward pays speed away from the start, on a flat floor) has no
preferred world direction, yet its policy sees world-frame x-y observations (the torso's
position and heading) and may learn one: a fine-tune that settles on one way to go leaves the
others. Rotating each sampled transition's world-frame vectors (observation and next
observation by the same angle, drawn uniformly per transition) gives Q and the sampler every
direction's version of each transition, so neither can prefer one. The egocentric fields
(joint states, body-frame velocity, IMU, forces) are unchanged by such a rotation. The symmetry
is exact for the reward and the kinematics; the suite's quadruped uses pyramidal friction cones,
whose edges follow the world axes, so its contact forces are the same in every direction only
nearly (tests/test_augment.py: exact with round cones).

The angles come from the replay buffer's generator, which the buffer saves with its rows, so a
resumed run draws what the uninterrupted one would have.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch


class PlanarRotation:
    """Rotate the x-y pairs starting at `columns` of `obs` and `next_obs` in a batch, by
    angles drawn from `generator` (the replay buffer's: on the batch's device)."""

    def __init__(self, columns: Sequence[int]) -> None:
        if not columns:
            raise ValueError("no world-frame x-y fields to rotate")
        self.columns = list(columns)

    def __call__(
        self, batch: dict[str, torch.Tensor], generator: torch.Generator
    ) -> dict[str, torch.Tensor]:
        obs = batch["obs"]
        angle = torch.rand(obs.shape[0], generator=generator, device=obs.device, dtype=obs.dtype)
        cos, sin = torch.cos(angle * (2 * math.pi)), torch.sin(angle * (2 * math.pi))
        out = dict(batch)
        for key in ("obs", "next_obs"):
            rotated = batch[key].clone()  # the batch's fields are views of one gathered table
            for x in self.columns:
                px, py = batch[key][:, x], batch[key][:, x + 1]
                rotated[:, x] = cos * px - sin * py
                rotated[:, x + 1] = sin * px + cos * py
            out[key] = rotated
        return out

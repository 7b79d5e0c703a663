"""Running whole episodes of a policy: evaluation and figures share this loop."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import dm_env
import numpy as np

from skilltransfer.envs import ObservationFlattener

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass
class EpisodeResult:
    """One finished episode: its return, length, how it ended and the flat observations."""

    return_: float
    length: int
    terminal: bool
    observations: list[np.ndarray] = field(default_factory=list)
    last: dm_env.TimeStep | None = None
    actions: list[np.ndarray] = field(default_factory=list)  # one per step taken
    rewards: list[float] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)  # `track()` after each observation


def run_episode(
    env: dm_env.Environment,
    flatten: ObservationFlattener,
    policy: Policy,
    recorder=None,
    episode: int = 0,
    tag: str = "eval",
    track: Callable[[], np.ndarray] | None = None,
) -> EpisodeResult:
    """Reset, act until the episode ends; log each TimeStep to `recorder` if given, and record
    `track()` (where the body is, from the physics) with each observation if given."""
    timestep = env.reset()
    obs = flatten(timestep.observation)
    observations, actions, rewards = [obs], [], []
    positions = [track()] if track is not None else []
    if recorder is not None:
        recorder.begin_episode(episode, tag)
    while True:
        action = None if timestep.last() else policy(obs)
        if recorder is not None:
            recorder.add_step(timestep, action)
        if action is None:
            break
        timestep = env.step(action)
        obs = flatten(timestep.observation)
        observations.append(obs)
        if track is not None:
            positions.append(track())
        actions.append(action)
        rewards.append(float(timestep.reward))
    if recorder is not None:
        recorder.end_episode()
    terminal = timestep.discount == 0.0
    return EpisodeResult(
        sum(rewards), len(rewards), terminal, observations, timestep, actions, rewards, positions
    )

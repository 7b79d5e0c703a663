"""Cheetah family: run in either direction (broad); run backward, and move backward or forward
slowly (targets).

Both tasks are the suite's `cheetah_run` with a different reward: the same model, Physics,
start state (joints uniform in their limits, then 200 settling steps) and observations
(`position`: 8, `velocity`: 9), so a checkpoint from one fits the others, `cheetah_run`
included. Episodes last 10 s at a 0.01 s control timestep (the physics timestep): 1000 steps.
"""

from __future__ import annotations

from dm_control.rl import control
from dm_control.suite import cheetah

from .rewards import speed_band, speed_ramp

TIME_LIMIT = 10.0  # seconds, as the suite's cheetah
RUN_SPEED = 10.0  # m/s at which the reward saturates, as the suite's cheetah_run
# the slow targets' band (m/s): the 100k-step run-any skills run faster (2-3 m/s)
SLOW_BAND, SLOW_MARGIN = (1.0, 1.5), 1.0


class RunAny(cheetah.Cheetah):
    """Run forward or backward; the reward depends on the speed only.

    r = min(|v| / 10, 1), v the torso subtree's horizontal velocity (m/s).
    Episode 10 s, control timestep 0.01 s (1000 steps).
    """

    def get_reward(self, physics: cheetah.Physics) -> float:
        return speed_ramp(abs(physics.speed()), RUN_SPEED)


class RunBackward(cheetah.Cheetah):
    """Run backward; forward motion earns nothing.

    r = min(max(-v, 0) / 10, 1), v the torso subtree's horizontal velocity (m/s).
    Episode 10 s, control timestep 0.01 s (1000 steps).
    """

    def get_reward(self, physics: cheetah.Physics) -> float:
        return speed_ramp(-physics.speed(), RUN_SPEED)


class Slow(cheetah.Cheetah):
    """Move at 1-1.5 m/s in one direction: a speed that the broad reward pays little for, so a
    skill that runs must slow down, and one that learned only the other direction must turn.

    r = tolerance(d * v, bounds (1, 1.5), margin 1, linear), d = -1 backward, +1 forward: 1 in
    the band, 0 at rest, moving the other way, or at 2.5 m/s and faster. Episode 10 s, control
    timestep 0.01 s.
    """

    def __init__(self, direction: int, random: int | None = None) -> None:
        super().__init__(random=random)
        self._direction = direction

    def get_reward(self, physics: cheetah.Physics) -> float:
        return speed_band(self._direction * physics.speed(), *SLOW_BAND, SLOW_MARGIN)


def _environment(task: cheetah.Cheetah) -> control.Environment:
    physics = cheetah.Physics.from_xml_string(*cheetah.get_model_and_assets())
    return control.Environment(physics, task, time_limit=TIME_LIMIT)


def run_any(seed: int | None = None) -> control.Environment:
    """`cheetah_run_any`, seeded like a suite task (`random=seed`)."""
    return _environment(RunAny(random=seed))


def run_backward(seed: int | None = None) -> control.Environment:
    """`cheetah_run_backward`, seeded like a suite task (`random=seed`)."""
    return _environment(RunBackward(random=seed))


def slow_backward(seed: int | None = None) -> control.Environment:
    """`cheetah_slow_backward`, seeded like a suite task (`random=seed`)."""
    return _environment(Slow(-1, random=seed))


def slow_forward(seed: int | None = None) -> control.Environment:
    """`cheetah_slow_forward`, seeded like a suite task (`random=seed`)."""
    return _environment(Slow(+1, random=seed))

"""Walker family: run in either direction (broad); run backward, and walk backward slowly
(targets).

Both tasks are the suite's `walker_run` with a different reward: the same model, Physics,
start state (random joint angles) and observations (`orientations`: 14, `height`: 1,
`velocity`: 9), so a checkpoint from one fits the others and the suite's walker tasks.
Episodes last 25 s at a 0.025 s control timestep: 1000 steps.

The reward has `walker_run`'s shape, the standing term times (1 + 5 speed term) / 6, with a
speed term that ignores the direction (broad) or pays backward motion only (target). The floor
of 1/6 for standing matters: without it (r = stand * speed term) a 50k-step walker_run_any
pretraining learned nothing (0.44 at 50k; docs/results.md), since a walker that has fallen
earns nothing for getting up. In the target, standing still and running forward both earn the
floor, backward running the rest; both tasks share the shape, so what is learned on the broad
one (values included) carries over.
"""

from __future__ import annotations

from dm_control.rl import control
from dm_control.suite import walker
from dm_control.utils import rewards

from .rewards import speed_band, speed_ramp

TIME_LIMIT = 25.0  # seconds, as the suite's walker
CONTROL_TIMESTEP = 0.025  # seconds, as the suite's walker
STAND_HEIGHT = 1.2  # torso height (m) above which the standing term is 1, as the suite's
RUN_SPEED = 8.0  # m/s at which the speed term saturates, as the suite's walker_run
# walker_slow_backward's band (m/s): halved from 0.75-1.25 by the transfer plan's pilot rule
# (docs/results/transfer/README.md#pilot-walker_slow_backward-tuning-seeds-0-and-1-not-a-result).
SLOW_BAND, SLOW_MARGIN = (0.4, 0.6), 0.4


def _stand_reward(physics: walker.Physics) -> float:
    """The suite's standing term: (3 tolerance(h >= 1.2, margin 0.6) + (1 + upright) / 2) / 4."""
    standing = rewards.tolerance(
        physics.torso_height(), bounds=(STAND_HEIGHT, float("inf")), margin=STAND_HEIGHT / 2
    )
    upright = (1 + physics.torso_upright()) / 2
    return (3 * standing + upright) / 4


def _run_reward(physics: walker.Physics, speed: float) -> float:
    """`walker_run`'s shape: stand * (1 + 5 speed_ramp(speed)) / 6 (a floor of stand / 6)."""
    return _stand_reward(physics) * (1 + 5 * speed_ramp(speed, RUN_SPEED)) / 6


class RunAny(walker.PlanarWalker):
    """Run forward or backward; the reward depends on the speed, not its sign.

    r = stand * (1 + 5 min(|v| / 8, 1)) / 6, v the torso subtree's horizontal velocity (m/s)
    and stand = (3 tolerance(torso height >= 1.2 m, margin 0.6) + (1 + torso_zz) / 2) / 4.
    Episode 25 s, control timestep 0.025 s (1000 steps).
    """

    def __init__(self, random: int | None = None) -> None:
        super().__init__(move_speed=RUN_SPEED, random=random)

    def get_reward(self, physics: walker.Physics) -> float:
        return _run_reward(physics, abs(physics.horizontal_velocity()))


class RunBackward(walker.PlanarWalker):
    """Run backward; standing still or moving forward earns only the standing floor.

    r = stand * (1 + 5 min(max(-v, 0) / 8, 1)) / 6, with v and stand as in `RunAny`.
    Episode 25 s, control timestep 0.025 s (1000 steps).
    """

    def __init__(self, random: int | None = None) -> None:
        super().__init__(move_speed=RUN_SPEED, random=random)

    def get_reward(self, physics: walker.Physics) -> float:
        return _run_reward(physics, -physics.horizontal_velocity())


class SlowBackward(walker.PlanarWalker):
    """Walk backward at 0.4-0.6 m/s, upright: running (what the broad reward pays most for)
    earns only the standing floor, as standing still does.

    r = stand * (1 + 5 band(-v)) / 6, band = tolerance(-v, bounds (0.4, 0.6), margin 0.4,
    linear): 1 in the band, 0 at rest, forward, or backward at 1 m/s and faster.
    Episode 25 s, control timestep 0.025 s (1000 steps).
    """

    def __init__(self, random: int | None = None) -> None:
        super().__init__(move_speed=RUN_SPEED, random=random)

    def get_reward(self, physics: walker.Physics) -> float:
        band = speed_band(-physics.horizontal_velocity(), *SLOW_BAND, SLOW_MARGIN)
        return _stand_reward(physics) * (1 + 5 * band) / 6


def _environment(task: walker.PlanarWalker) -> control.Environment:
    physics = walker.Physics.from_xml_string(*walker.get_model_and_assets())
    return control.Environment(
        physics, task, time_limit=TIME_LIMIT, control_timestep=CONTROL_TIMESTEP
    )


def run_any(seed: int | None = None) -> control.Environment:
    """`walker_run_any`, seeded like a suite task (`random=seed`)."""
    return _environment(RunAny(random=seed))


def run_backward(seed: int | None = None) -> control.Environment:
    """`walker_run_backward`, seeded like a suite task (`random=seed`)."""
    return _environment(RunBackward(random=seed))


def slow_backward(seed: int | None = None) -> control.Environment:
    """`walker_slow_backward`, seeded like a suite task (`random=seed`)."""
    return _environment(SlowBackward(random=seed))

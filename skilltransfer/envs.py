"""The task catalog and `make_env`, the one way to build an environment as the agent sees it.

Every environment is a `dm_env.Environment` whose actions lie in [-1, 1]^d (mapped affinely to
the task's own bounds) and whose observations stay a dict of named arrays, so that rollouts can
log them by name. `ObservationFlattener` turns that dict into the flat vector the agent reads,
in the spec's own (recorded) order.

The catalog holds every dm_control suite task as `<domain>_<task>`, the multigoal tasks and the
custom tasks of `tasks/` (broad pretraining rewards and the targets they serve; see
docs/tasks.md). Tasks of one *family* have identical observation and action specs, so a
checkpoint trained on one member fits every other. A suite task's family is its domain, except
where the domain's tasks disagree on specs (`_SUITE_FAMILIES`); the custom quadruped tasks add
world-frame observations, so the suite's quadruped tasks are not in family "quadruped".
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import dm_env
import numpy as np
from dm_env import specs

from skilltransfer.errors import suggest
from skilltransfer.platform import choose_gl_backend


@dataclass(frozen=True)
class TaskInfo:
    """One catalog entry: how to build the raw task and how to describe it."""

    name: str
    family: str
    description: str
    build: Callable[[int], dm_env.Environment]
    # observation keys of world-frame x-y vectors about the start, on tasks whose reward and
    # dynamics are the same under any rotation about it (train.augment_rotation rotates them)
    xy_fields: tuple[str, ...] = ()


def _multigoal(paying_goals):
    from skilltransfer.tasks.multigoal import MultiGoal

    return lambda seed: MultiGoal(paying_goals=paying_goals, seed=seed)


def _lines(axes):
    from skilltransfer.tasks.multigoal import LineTask

    return lambda seed: LineTask(axes, seed=seed)


def _custom(build: Callable[..., dm_env.Environment], *args: str):
    """Build a custom task: `build(*args, seed)`."""
    return lambda seed: build(*args, seed)


def _suite_task(domain: str, task: str):
    def build(seed: int) -> dm_env.Environment:
        from dm_control import suite

        return suite.load(domain, task, task_kwargs={"random": seed})

    return build


# Suite tasks whose specs differ from the rest of their domain get a family of their own (named
# after them, or after what the members share); every other suite task's family is its domain.
# tests/test_envs.py checks the rule over the whole catalog, so a new dm_control release that
# changes specs shows up there.
_SUITE_FAMILIES: dict[str, str] = {
    "cartpole_two_poles": "cartpole_two_poles",
    "cartpole_three_poles": "cartpole_three_poles",
    "dog_fetch": "dog_fetch",
    "finger_turn_easy": "finger_turn",
    "finger_turn_hard": "finger_turn",
    "fish_swim": "fish_swim",
    "humanoid_run_pure_state": "humanoid_run_pure_state",
    "lqr_lqr_6_2": "lqr_lqr_6_2",
    # Family "quadruped" is the custom tasks', which observe the torso's world position.
    "quadruped_walk": "quadruped_move",
    "quadruped_run": "quadruped_move",
    "quadruped_escape": "quadruped_escape",
    "quadruped_fetch": "quadruped_fetch",
    "stacker_stack_4": "stacker_stack_4",
    # Family "swimmer" is swimmer6 and the custom swimmer_swim_any, which shares its specs.
    "swimmer_swimmer15": "swimmer_swimmer15",
}


def _custom_tasks() -> list[TaskInfo]:
    """The tasks of tasks/: each broad task is listed before the targets it serves."""
    from skilltransfer.tasks import cheetah, swimmer, walker

    # The slow targets' bands are tuned by pilots (docs/results/transfer/), so read, not copied.
    (c_lo, c_hi), (w_lo, w_hi) = cheetah.SLOW_BAND, walker.SLOW_BAND
    return [
        TaskInfo(
            "cheetah_run_any",
            "cheetah",
            "broad: run forward or backward, r = min(|v|/10, 1)",
            _custom(cheetah.run_any),
        ),
        TaskInfo(
            "cheetah_run_backward",
            "cheetah",
            "target: run backward, r = min(max(-v, 0)/10, 1)",
            _custom(cheetah.run_backward),
        ),
        TaskInfo(
            "cheetah_slow_backward",
            "cheetah",
            f"target: move backward slowly, r = 1 at -v in [{c_lo:g}, {c_hi:g}] m/s, 0 at 0 and "
            f"{c_hi + cheetah.SLOW_MARGIN:g} m/s",
            _custom(cheetah.slow_backward),
        ),
        TaskInfo(
            "cheetah_slow_forward",
            "cheetah",
            f"target: move forward slowly, r = 1 at v in [{c_lo:g}, {c_hi:g}] m/s, 0 at 0 and "
            f"{c_hi + cheetah.SLOW_MARGIN:g} m/s",
            _custom(cheetah.slow_forward),
        ),
        TaskInfo(
            "walker_run_any",
            "walker",
            "broad: run forward or backward, r = stand * (1 + 5 min(|v|/8, 1)) / 6",
            _custom(walker.run_any),
        ),
        TaskInfo(
            "walker_run_backward",
            "walker",
            "target: run backward, r = stand * (1 + 5 min(max(-v, 0)/8, 1)) / 6",
            _custom(walker.run_backward),
        ),
        TaskInfo(
            "walker_slow_backward",
            "walker",
            "target: walk backward slowly, r = stand * (1 + 5 band(-v)) / 6, "
            f"band 1 at {w_lo:g}-{w_hi:g}",
            _custom(walker.slow_backward),
        ),
        *_quadruped_tasks(),
        TaskInfo(
            "swimmer_swim_any",
            "swimmer",
            "broad: 6-link swimmer, swim in any direction, r = min(|v|/0.2, 1)",
            _custom(swimmer.swim_any),
        ),
    ]


QUADRUPED_XY = ("position", "heading")  # the family's world-frame observations


def _quadruped_tasks() -> list[TaskInfo]:
    """The quadruped family of tasks/quadruped.py: broad tasks, the composition pair, goals."""
    from skilltransfer.tasks import quadruped

    return [
        TaskInfo(
            "quadruped_run_any",
            "quadruped",
            "broad: run in any direction, r = upright * (1 + min(|v_xy|/5, 1)) / 2",
            _custom(quadruped.run_any),
            xy_fields=QUADRUPED_XY,
        ),
        TaskInfo(
            "quadruped_walk_away",
            "quadruped",
            "broad: walk away from the start, r = upright * (1 + clip(v_away/0.5, -1, 1)) / 2",
            _custom(quadruped.walk_away),
            xy_fields=QUADRUPED_XY,
        ),
        TaskInfo(
            "quadruped_trot_away",
            "quadruped",
            "broad: walk_away paying on to 1 m/s, r = upright * (1 + clip(v_away/0.5, -1, 2)) / 3",
            _custom(quadruped.trot_away),
            xy_fields=QUADRUPED_XY,
        ),
        TaskInfo(
            "quadruped_walk_x",
            "quadruped",
            "part: walk along world +x, r = upright * (1 + clip(v_x/0.5, -1, 1)) / 2",
            _custom(quadruped.walk_along, "x"),
        ),
        TaskInfo(
            "quadruped_walk_y",
            "quadruped",
            "part: walk along world +y, r = upright * (1 + clip(v_y/0.5, -1, 1)) / 2",
            _custom(quadruped.walk_along, "y"),
        ),
        TaskInfo(
            "quadruped_walk_xy",
            "quadruped",
            "composite: the mean of quadruped_walk_x's and _y's rewards (walk diagonally)",
            _custom(quadruped.walk_along, "xy"),
        ),
        TaskInfo(
            "quadruped_goal_wall",
            "quadruped",
            "target: reach (7, 0) behind a wall, r = upright * (1 + progress on the free path) / 2",
            _custom(quadruped.goal, "wall"),
        ),
        TaskInfo(
            "quadruped_goal_hallway",
            "quadruped",
            "target: from the end of a corridor to (3.5, 3.5) beside it, round its right wall",
            _custom(quadruped.goal, "hallway"),
        ),
        TaskInfo(
            "quadruped_goal_umaze",
            "quadruped",
            "target: out of a U that opens away from (4, 0), around an arm, to the goal",
            _custom(quadruped.goal, "umaze"),
        ),
    ]


def _catalog() -> dict[str, TaskInfo]:
    from dm_control import suite

    from skilltransfer.tasks.multigoal import ALL_GOALS

    catalog = {
        "multigoal": TaskInfo(
            "multigoal",
            "multigoal",
            "2-D point, four equal goals (Haarnoja et al. 5.1)",
            _multigoal(ALL_GOALS),
        ),
        "multigoal_single": TaskInfo(
            "multigoal_single",
            "multigoal",
            "multigoal where only the (5, 0) goal pays",
            _multigoal(ALL_GOALS[:1]),
        ),
        # The composition pairs (docs/compose.md): OR of two goals, AND of two lines.
        "multigoal_up": TaskInfo(
            "multigoal_up",
            "multigoal",
            "multigoal where only the (0, 5) goal pays",
            _multigoal(ALL_GOALS[2:3]),
        ),
        "multigoal_right_up": TaskInfo(
            "multigoal_right_up",
            "multigoal",
            "multigoal where (5, 0) and (0, 5) pay",
            _multigoal((ALL_GOALS[0], ALL_GOALS[2])),
        ),
        "multigoal_x5": TaskInfo(
            "multigoal_x5",
            "multigoal",
            "2-D point paid for nearing the line x = 5; no goal",
            _lines((0,)),
        ),
        "multigoal_y5": TaskInfo(
            "multigoal_y5",
            "multigoal",
            "2-D point paid for nearing the line y = 5; no goal",
            _lines((1,)),
        ),
        "multigoal_corner": TaskInfo(
            "multigoal_corner",
            "multigoal",
            "mean of multigoal_x5 and _y5: best at (5, 5)",
            _lines((0, 1)),
        ),
    }
    for domain, task in suite.ALL_TASKS:
        name = f"{domain}_{task}"
        catalog[name] = TaskInfo(
            name,
            _SUITE_FAMILIES.get(name, domain),
            f"dm_control suite {domain}/{task}",
            _suite_task(domain, task),
        )
    for info in _custom_tasks():
        catalog[info.name] = info
    return catalog


_CATALOG: dict[str, TaskInfo] | None = None


def catalog() -> dict[str, TaskInfo]:
    """All tasks by name (built once, on first use: importing dm_control takes a moment)."""
    global _CATALOG
    if _CATALOG is None:
        choose_gl_backend()  # before dm_control's first import, for programs without the CLI
        logging.getLogger("absl").addFilter(_hide_suite_model_deprecation)
        _CATALOG = _catalog()
    return _CATALOG


def _hide_suite_model_deprecation(record: logging.LogRecord) -> bool:
    """dm_control's own cheetah model uses a MuJoCo attribute deprecated in MuJoCo 4; the
    warning comes on every build and is nothing a user can act on."""
    return "settotalmass" not in record.getMessage()


def task_info(task: str) -> TaskInfo:
    """The catalog entry for `task`; an unknown name raises a UserError naming close ones."""
    entries = catalog()
    if task not in entries:
        raise suggest(task, entries, "task")
    return entries[task]


def make_env(task: str, seed: int = 0) -> dm_env.Environment:
    """Build `task` exactly as the agent sees it: actions in [-1, 1], dict observations."""
    return NormalizedActions(task_info(task).build(seed))


def episode_steps(env: dm_env.Environment) -> int | None:
    """Steps in a full episode of `env` (wrapped or raw); None when episodes never time out."""
    env = getattr(env, "unwrapped", env)
    if hasattr(env, "episode_steps"):  # multigoal
        return int(env.episode_steps)
    # dm_control's control.Environment keeps time_limit / control_timestep only here.
    limit = getattr(env, "_step_limit", float("inf"))
    return None if limit == float("inf") else round(limit)


class NormalizedActions(dm_env.Environment):
    """Maps actions from [-1, 1]^d to the wrapped task's bounds; forwards everything else.

    `.physics` and `.task` (and any other attribute) resolve on the wrapped environment, so a
    MuJoCo task looks like dm_control's `control.Environment`.
    """

    def __init__(self, env: dm_env.Environment) -> None:
        self._env = env
        spec = env.action_spec()
        self._low = np.broadcast_to(np.asarray(spec.minimum, dtype=np.float64), spec.shape)
        self._high = np.broadcast_to(np.asarray(spec.maximum, dtype=np.float64), spec.shape)
        self._spec = specs.BoundedArray(spec.shape, np.float64, -1.0, 1.0, spec.name)

    def __getattr__(self, name: str):
        return getattr(self._env, name)

    @property
    def unwrapped(self) -> dm_env.Environment:
        return self._env

    def to_task_action(self, action: np.ndarray) -> np.ndarray:
        action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        return self._low + (action + 1.0) * 0.5 * (self._high - self._low)

    def reset(self) -> dm_env.TimeStep:
        return self._env.reset()

    def step(self, action: np.ndarray) -> dm_env.TimeStep:
        return self._env.step(self.to_task_action(action))

    def observation_spec(self):
        return self._env.observation_spec()

    def action_spec(self) -> specs.BoundedArray:
        return self._spec


class ObservationFlattener:
    """Dict observation -> flat float32 vector, in the observation spec's order."""

    def __init__(self, observation_spec) -> None:
        self.keys = list(observation_spec.keys())
        self.shapes = [tuple(observation_spec[k].shape) for k in self.keys]
        self.sizes = [int(np.prod(shape)) for shape in self.shapes]
        self.dim = int(sum(self.sizes))

    def __call__(self, observation) -> np.ndarray:
        parts = [np.asarray(observation[k], dtype=np.float32).reshape(-1) for k in self.keys]
        return np.concatenate(parts) if parts else np.zeros(0, np.float32)

    def span(self, key: str) -> tuple[int, int]:
        """The columns [start, stop) of a flat vector that hold `key`."""
        index = self.keys.index(key)
        start = sum(self.sizes[:index])
        return start, start + self.sizes[index]

    def field(self, flat: np.ndarray, key: str) -> np.ndarray:
        """The part of a flat vector (or of a stack of them, last axis) that holds `key`."""
        start, stop = self.span(key)
        return np.asarray(flat)[..., start:stop]

    def columns(self, keys: Sequence[str]) -> list[int]:
        """The first column of each named 2-vector field (skilltransfer.augment rotates them)."""
        spans = [self.span(k) if k in self.keys else (0, 0) for k in keys]
        for key, (start, stop) in zip(keys, spans, strict=True):
            if stop - start != 2:
                raise ValueError(f"{key!r} is not a 2-vector field of {self.keys}")
        return [start for start, _ in spans]

    def describe(self) -> list[dict]:
        """The order and shapes, for checkpoints and rollout metadata."""
        return [{"name": k, "shape": list(s)} for k, s in zip(self.keys, self.shapes, strict=True)]

"""The multigoal point task of Haarnoja et al. (2017), section 5.1, exactly as the authors' code.

A point in the plane moves by its (clipped) action; four goals pay equally, so the optimal
maximum-entropy policy is multimodal.

    s' = clip(s + clip(a, -1, 1), -7, 7)
    r  = -30 ||a||^2 - min_g ||s' - g||^2  (+10 and termination when min_g ||s' - g|| < 1)
    s_0 ~ N(0, 0.1^2 I), 30 steps per episode (a time limit: the last step bootstraps).

`MultiGoal(goals=((5, 0),))` pays and ends only at (5, 0): the transfer target
`multigoal_single`. The distance cost still uses all four goals, so that the two tasks differ
only in which goals pay, not in the cost landscape around the start.

The composition tasks (docs/compose.md) are variants of one of these two kinds:

* OR: `multigoal_single` and `multigoal_up` pay one goal each, `multigoal_right_up` pays both,
  so "reach either" is the soft maximum of the two single-goal skills (van Niekerk et al. 2019).
* AND: `LineTask` replaces the distance cost by the distance to the line x = 5
  (`multigoal_x5`) or y = 5 (`multigoal_y5`), with no goal and no termination; their mean is
  `multigoal_corner`, whose optimum is the corner (5, 5) where both good regions overlap.
"""

from __future__ import annotations

from collections.abc import Sequence

import dm_env
import numpy as np
from dm_env import specs

ALL_GOALS = ((5.0, 0.0), (-5.0, 0.0), (0.0, 5.0), (0.0, -5.0))


class MultiGoal(dm_env.Environment):
    """2-D point mass with four goals; `dm_env` API, observation `{"position": [x, y]}`."""

    episode_steps = 30
    action_cost = 30.0
    distance_cost = 1.0
    goal_reward = 10.0
    goal_radius = 1.0
    bound = 7.0

    def __init__(
        self,
        paying_goals: Sequence[tuple[float, float]] = ALL_GOALS,
        init_sigma: float = 0.1,
        seed: int | None = None,
    ) -> None:
        self.cost_goals = np.asarray(ALL_GOALS, dtype=np.float64)
        self.paying_goals = np.asarray(paying_goals, dtype=np.float64)
        self.init_sigma = init_sigma
        self._rng = np.random.default_rng(seed)
        self._position = np.zeros(2)
        self._step = 0
        self._needs_reset = True

    @property
    def position(self) -> np.ndarray:
        """The point's x-y now (a copy)."""
        return self._position.copy()

    # dm_env API -------------------------------------------------------------------------
    def reset(self) -> dm_env.TimeStep:
        self._position = self._rng.normal(0.0, self.init_sigma, size=2)
        self._step = 0
        self._needs_reset = False
        return dm_env.restart(self._observation())

    def step(self, action: np.ndarray) -> dm_env.TimeStep:
        if self._needs_reset:
            return self.reset()
        action = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        self._position = np.clip(self._position + action, -self.bound, self.bound)
        self._step += 1
        reward = self.reward(action, self._position)
        observation = self._observation()
        if self.at_goal(self._position):
            self._needs_reset = True
            return dm_env.termination(reward, observation)
        if self._step >= self.episode_steps:
            self._needs_reset = True
            return dm_env.truncation(reward, observation)
        return dm_env.transition(reward, observation)

    def observation_spec(self) -> dict[str, specs.BoundedArray]:
        return {
            "position": specs.BoundedArray((2,), np.float64, -self.bound, self.bound, "position")
        }

    def action_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray((2,), np.float64, -1.0, 1.0, "velocity")

    # The task's pieces, public so tests and figures use the same formulas -----------------
    def cost(self, action: np.ndarray, position: np.ndarray) -> float:
        """-reward without the goal bonus: 30 ||a||^2 + min_g ||s' - g||^2."""
        distances = np.sum((self.cost_goals - position) ** 2, axis=-1)
        return float(self.action_cost * np.sum(action**2) + self.distance_cost * distances.min())

    def reward(self, action: np.ndarray, position: np.ndarray) -> float:
        bonus = self.goal_reward if self.at_goal(position) else 0.0
        return -self.cost(action, position) + bonus

    def goal_index(self, position: np.ndarray) -> int | None:
        """Index into `paying_goals` of the goal within reach of `position`, else None."""
        distances = np.linalg.norm(self.paying_goals - position, axis=-1)
        index = int(np.argmin(distances))
        return index if distances[index] < self.goal_radius else None

    def at_goal(self, position: np.ndarray) -> bool:
        return self.goal_index(position) is not None

    def _observation(self) -> dict[str, np.ndarray]:
        return {"position": self._position.copy()}


class LineTask(MultiGoal):
    """The point mass paid for its distance to lines instead of goals; no goal, no end.

        r = -30 ||a||^2 - mean_l (s'_{axis_l} - 5)^2,  30 steps,

    over the lines `axes` (0: x = 5, 1: y = 5). One line is one half of the AND pair; both
    lines are the mean of the pair's rewards, the task the AND of the two skills should solve.
    A line's good region is within `goal_radius` of it (`in_region`).
    """

    target = 5.0

    def __init__(
        self, axes: Sequence[int], init_sigma: float = 0.1, seed: int | None = None
    ) -> None:
        super().__init__(paying_goals=(), init_sigma=init_sigma, seed=seed)
        self.axes = tuple(axes)

    def cost(self, action: np.ndarray, position: np.ndarray) -> float:
        line = np.mean([(position[axis] - self.target) ** 2 for axis in self.axes])
        return float(self.action_cost * np.sum(action**2) + self.distance_cost * line)

    def goal_index(self, position: np.ndarray) -> int | None:
        return None  # nothing pays a bonus or ends the episode

    def in_region(self, position: np.ndarray) -> bool:
        """Within `goal_radius` of every one of this task's lines."""
        return all(abs(position[axis] - self.target) < self.goal_radius for axis in self.axes)


def plot_trajectories(
    paths: Sequence[np.ndarray],
    out_path,
    title: str = "",
    paying_goals: Sequence[tuple[float, float]] = ALL_GOALS,
    goal_counts: Sequence[int] | None = None,
    lines: Sequence[int] | None = None,
) -> None:
    """The paper's figure: trajectories (each (T, 2)) over the contours of the cost.

    Contours show min_g ||s - g||^2, the position part of the cost; goals are marked with
    their reach radius (dashed where they pay, dotted where they do not) and, given
    `goal_counts` (one per paying goal, in order), the number of episodes that ended there.
    With `lines` (a `LineTask`'s axes) the contours are that task's distance cost instead and
    each line's good region is shaded. A legend and a caption under the axes say what each
    mark is.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.artist import Artist
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    grid = np.linspace(-7, 7, 201)
    xx, yy = np.meshgrid(grid, grid)
    points = np.stack([xx, yy], axis=-1)[..., None, :]
    cost = np.min(np.sum((points - np.asarray(ALL_GOALS)) ** 2, axis=-1), axis=-1)
    if lines:
        target, radius = LineTask.target, LineTask.goal_radius
        cost = np.mean([(points[..., 0, axis] - target) ** 2 for axis in lines], axis=0)
    fig, ax = plt.subplots(figsize=(5.6, 5.6), dpi=120)
    for axis in lines or ():
        span = (target - radius, target + radius)
        (ax.axvspan if axis == 0 else ax.axhspan)(*span, color="tab:blue", alpha=0.12)
    contours = ax.contour(xx, yy, cost, levels=12, cmap="viridis", linewidths=0.8)
    ax.clabel(contours, inline=True, fontsize=6, fmt="%.0f")
    for path in paths:
        path = np.asarray(path)
        ax.plot(path[:, 0], path[:, 1], color="tab:red", linewidth=0.8, alpha=0.7)
    paying = [tuple(map(float, g)) for g in paying_goals]
    counts = dict(zip(paying, goal_counts)) if goal_counts is not None else {}
    for goal in ALL_GOALS if not lines else ():  # a line task has no goals
        pays = tuple(goal) in paying
        style = "--" if pays else ":"
        ax.add_patch(plt.Circle(goal, 1.0, fill=False, color="black", linestyle=style))
        if tuple(goal) in counts:
            label = f"{counts[tuple(goal)]} of {len(paths)} ended here"
        else:
            label = "" if pays else "pays nothing"
        if label:
            below = goal[1] <= 0  # outside the circle, toward the nearer edge of the plot
            ax.text(
                goal[0],
                goal[1] + (-1.2 if below else 1.2),
                label,
                ha="center",
                va="top" if below else "bottom",
                fontsize=8,
                bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.8},
            )
    ax.plot(0, 0, "k+", markersize=10)
    ax.set(xlim=(-7, 7), ylim=(-7, 7), aspect="equal", xlabel="x", ylabel="y")
    ax.set_title(title, fontsize=9)
    handles: list[Artist] = [
        Line2D([], [], color="tab:red", linewidth=1, label="one episode's path"),
        Line2D([], [], color="black", linestyle="--", label="paying goal (radius 1)"),
        Line2D([], [], color="black", marker="+", linestyle="", markersize=8, label="start"),
        Line2D([], [], color=plt.get_cmap("viridis")(0.5), label="distance cost contours"),
    ]
    if lines:
        handles[1] = Patch(color="tab:blue", alpha=0.12, label="good region (within 1)")
    elif len(paying) < len(ALL_GOALS):
        handles.insert(
            2, Line2D([], [], color="black", linestyle=":", label="goal that pays nothing")
        )
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3,
              fontsize=7, frameon=False)  # fmt: skip
    caption = (
        "Label at each goal: episodes that ended there (an episode ends on entering a paying\n"
        "goal; the others run out of time). Contours: min over the four goals of ||s - g||^2."
    )
    if lines:
        names = " and ".join("x = 5" if axis == 0 else "y = 5" for axis in lines)
        caption = (
            f"Shaded: within 1 of {names} (the good region). No goal pays or ends an episode.\n"
            "Contours: the task's distance cost, the mean squared distance to its lines."
        )
    ax.text(0.5, -0.24, caption, transform=ax.transAxes, ha="center", va="top", fontsize=7)
    fig.savefig(out_path, bbox_inches="tight")
    plt.close(fig)

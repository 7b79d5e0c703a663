"""Quadruped family: run, walk away or trot away, in any direction (broad); reach a goal behind
walls; walk along a world axis, or two at once (the locomotion pair of skill composition).

The quadruped stands in for the Ant of Haarnoja et al. (2017), section 5.3: pretrain on
"run in any direction", fine-tune on goals that walls hide from the straight path. Every member
uses the suite's quadruped model and Physics, an upright start with a uniformly random heading
at the origin (dropped from the lowest height without contacts) and the suite's observations
plus two world-frame ones a goal task needs:

    egocentric_state 44, torso_velocity 3, torso_upright 1, imu 6, force_torque 24  (the suite's)
    position 2   the torso's world x-y position (m)
    heading  2   the torso's forward axis projected on the floor ((cos, sin) of the yaw when
                 upright)

so the family's specs differ from the suite's quadruped tasks (which form their own families).
Episodes last 20 s at a 0.02 s control timestep: 1000 steps.

The start is upright, as the paper's Ant, not the suite's uniformly random orientation: with
that, most episodes start tilted or upside down, and a 500k-step pretraining never learned to
right itself: it stood (460 and 527) in two episodes of a 10-episode evaluation and lay (11-34)
in the other eight, so a transfer comparison would measure the start lottery rather
than the skill (docs/results.md).

Goal layouts, in the plan (x, y) with the start at the origin; every wall is a box 1 m high and
0.2 m thick; a straight run toward the goal hits a wall in each, and each asks for another way
around (lengths of the shortest free path at the start, 0.6 m from every wall, in brackets):

    wall     one wall across the straight path, x 3.9..4.1, y -3..3; goal (7, 0) [10.6 m].
    umaze    the start inside a U (walls 1.3 m away) that opens away from the goal: out
             backward, around an arm, on past the U's bottom; goal (4, 0) [9.1 m].
    hallway  the start at the closed end of a corridor 2.6 m wide along +y, 6 m long; the goal
             (3.5, 3.5) lies beside it, past its right wall: up the corridor, round the wall's
             end and back down [8.7 m].

The goal reward follows the shortest free path (tasks/geodesic.py), so every step along the
way around pays; until 2026-12-19 it was a Gaussian of the straight-line distance, which paid
most for pressing against the wall that hides the goal, and umaze was the wall layout with two
arms that no episode reached (its results were the wall's: docs/results.md).
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

import mujoco
import numpy as np
from dm_control.rl import control
from dm_control.suite import common, quadruped
from dm_control.utils import rewards
from lxml import etree

from .geodesic import FreePath
from .rewards import speed_ramp

TIME_LIMIT = 20.0  # seconds, as the suite's quadruped
CONTROL_TIMESTEP = 0.02  # seconds, as the suite's quadruped
RUN_SPEED = 5.0  # m/s at which the speed term saturates, as the suite's quadruped_run
WALK_SPEED = 0.5  # m/s, as the suite's quadruped_walk
TROT_SPEED = 1.0  # m/s: quadruped_trot_away's saturation, twice the criterion's 0.4 m/s net
WALL_HEIGHT = 1.0  # m; the torso rides ~0.6 m high, so it cannot step over a wall
# the torso's clearance from a wall on the goal reward's path: half the body's width with legs
PATH_CLEARANCE = 0.6

Rect = tuple[float, float, float, float]  # x_min, x_max, y_min, y_max in metres


@dataclass(frozen=True)
class Layout:
    """Walls and a goal in the plan; the quadruped starts at the origin."""

    name: str
    goal: tuple[float, float]
    walls: tuple[Rect, ...]

    def free_path(self) -> FreePath:
        return FreePath(self.goal, self.walls, PATH_CLEARANCE)


LAYOUTS: dict[str, Layout] = {
    "wall": Layout("wall", goal=(7.0, 0.0), walls=((3.9, 4.1, -3.0, 3.0),)),
    "umaze": Layout(
        "umaze",
        goal=(4.0, 0.0),
        walls=((1.3, 1.5, -1.5, 1.5), (-0.7, 1.3, 1.3, 1.5), (-0.7, 1.3, -1.5, -1.3)),
    ),
    "hallway": Layout(
        "hallway",
        goal=(3.5, 3.5),
        walls=((-1.5, -1.3, -1.5, 4.5), (1.3, 1.5, -1.5, 4.5), (-1.3, 1.3, -1.5, -1.3)),
    ),
}


class Physics(quadruped.Physics):
    """The suite's quadruped Physics plus world-frame features of the torso."""

    def torso_xy(self) -> np.ndarray:
        """The torso's world x-y position (m)."""
        return self.named.data.xpos["torso"][:2].copy()

    def heading(self) -> np.ndarray:
        """The torso's forward (x) axis projected on the floor; unit length when upright."""
        rotation = self.named.data.xmat["torso"].reshape(3, 3)
        return rotation[:2, 0].copy()

    def away(self) -> np.ndarray:
        """The unit vector from the start (the origin) to the torso in the floor's plane; at the
        start itself, along the torso's horizontal velocity (any direction is away there)."""
        position = self.torso_xy()
        distance = float(np.linalg.norm(position))
        if distance > 1e-6:
            return position / distance
        velocity = self.world_velocity()[:2]
        return velocity / (np.linalg.norm(velocity) + 1e-12)

    def world_velocity(self) -> np.ndarray:
        """The torso's velocity in the world frame: the suite's `torso_velocity`, rotated."""
        rotation = self.named.data.xmat["torso"].reshape(3, 3)
        return rotation @ self.torso_velocity()


def walk_move(speed: float, full_speed: float = WALK_SPEED) -> float:
    """The walking tasks' move term of a speed (m/s) along their direction: 0 at -0.5 (walking
    back), 1 at `full_speed` (the suite's quadruped_walk speed, 0.5, unless given) and beyond;
    linear between, so 1/2 at rest when full_speed is 0.5 and 1/3 when it is 1."""
    return rewards.tolerance(
        speed,
        bounds=(full_speed, float("inf")),
        margin=full_speed + WALK_SPEED,
        value_at_margin=0,
        sigmoid="linear",
    )


def upright(physics: Physics) -> float:
    """The suite's upright term: (1 + torso_zz) / 2, 1 upright and 0 upside down."""
    return rewards.tolerance(
        physics.torso_upright(),
        bounds=(1.0, float("inf")),
        margin=2.0,
        value_at_margin=0,
        sigmoid="linear",
    )


class _QuadrupedTask(quadruped.Move):
    """The suite's `Move` task with an upright start and the family's observations."""

    def __init__(self, random: int | None = None) -> None:
        super().__init__(desired_speed=RUN_SPEED, random=random)
        # a measurement may fix the next starts' heading (radians); drawn all the same, so the
        # random stream stays the same (benchmarks/travel_headings.py)
        self.start_yaw: float | None = None

    def initialize_episode(self, physics: Physics) -> None:
        """Upright at the origin, heading uniform in [-pi, pi) (or `start_yaw`), just above the
        floor."""
        yaw = self.random.uniform(-np.pi, np.pi)
        if self.start_yaw is not None:
            yaw = self.start_yaw
        orientation = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])  # about z
        quadruped._find_non_contacting_height(physics, orientation)
        # Skip `Move.initialize_episode`, which would draw a random orientation instead.
        super(quadruped.Move, self).initialize_episode(physics)

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        obs = collections.OrderedDict()
        obs["egocentric_state"] = physics.egocentric_state()
        obs["torso_velocity"] = physics.torso_velocity()
        obs["torso_upright"] = physics.torso_upright()
        obs["imu"] = physics.imu()
        obs["force_torque"] = physics.force_torque()
        obs["position"] = physics.torso_xy()
        obs["heading"] = physics.heading()
        return obs


class RunAny(_QuadrupedTask):
    """Run in any horizontal direction; the reward depends on the speed only.

    r = upright * (1 + min(||v_xy|| / 5, 1)) / 2, v_xy the torso's horizontal velocity in the
    world frame (m/s), upright = (1 + torso_zz) / 2: the suite's quadruped_run shape (its move
    term is 1/2 at rest, 1 at 5 m/s), with the speed in any direction instead of forward.
    The floor matters: without it (r = upright * min(||v_xy|| / 5, 1)) a quadruped that has
    not learned to move earns nearly nothing for being upright, and pretrainings of 113k and
    70k steps learned nothing (docs/results.md). Episode 20 s, control timestep 0.02 s
    (1000 steps).
    """

    def get_reward(self, physics: Physics) -> float:
        speed = float(np.linalg.norm(physics.world_velocity()[:2]))
        return upright(physics) * (1 + speed_ramp(speed, RUN_SPEED)) / 2


class WalkAway(_QuadrupedTask):
    """Walk away from the start in any direction; rocking in place earns no more than standing.

    r = upright * (1 + clip(v_away / 0.5, -1, 1)) / 2, v_away = v_xy . p / ||p||: the torso's
    horizontal world velocity (m/s) along the direction from the start (the origin) to the
    torso's position p (along v_xy itself while p = 0). The move term is 0 walking back at
    0.5 m/s, 1/2 at rest, 1 walking away at 0.5 m/s or faster (the suite's quadruped_walk
    speed). Below that speed each step's gain over standing is proportional to the distance it
    adds, so what pays is getting away. A reward on the speed alone, ||v_xy|| as in run_any
    with 0.5 m/s in place of 5, is earned by rocking on the spot: a 150k-step pretraining on it
    scored 780 and ended 1.1 m from the start after 20 s (docs/results.md). Episode 20 s,
    control timestep 0.02 s (1000 steps).

    `full_speed` = TROT_SPEED is quadruped_trot_away: the same slope, paying on up to 1 m/s,
    r = upright * (1 + clip(v_away / 0.5, -1, 2)) / 3, which is 2/3 of walk_away's reward
    below 0.5 m/s (so reward scale 450 there is walk_away's 300). Walk_away stops paying at
    0.5 m/s, leaving a skill no margin over the travel criterion's 0.4 m/s net
    (docs/results/quadruped_travel/).
    """

    def __init__(self, full_speed: float = WALK_SPEED, random: int | None = None) -> None:
        super().__init__(random=random)
        self.full_speed = full_speed

    def get_reward(self, physics: Physics) -> float:
        v_away = float(physics.world_velocity()[:2] @ physics.away())
        return upright(physics) * walk_move(v_away, self.full_speed)


class WalkAlong(_QuadrupedTask):
    """Walk along fixed world directions, whatever the start heading: the mean of their move terms.

    r = upright * mean_d walk_move(v_xy . d), d unit vectors of the plane, walk_move WalkAway's
    move term (1/2 at rest, 1 at 0.5 m/s along d). One direction, +x or +y, is one part of the
    locomotion composition (docs/results/compose/): a skill that walks along its axis. Both at
    once pays the mean of the two parts' rewards, the task that their AND composite (the mean of
    their soft Qs) aims at: walking diagonally at speed u pays sqrt(2) times the move gain of
    walking along one axis at u (below 0.5 m/s per axis). Episode 20 s, 1000 steps.
    """

    def __init__(
        self, directions: tuple[tuple[float, float], ...], random: int | None = None
    ) -> None:
        super().__init__(random=random)
        self.directions = np.array(directions, dtype=float)

    def get_reward(self, physics: Physics) -> float:
        along = self.directions @ physics.world_velocity()[:2]
        return upright(physics) * float(np.mean([walk_move(float(v)) for v in along]))


class Goal(_QuadrupedTask):
    """Reach the layout's goal around its walls, paid for progress along the way around.

    r = upright * (1 + progress) / 2, progress = max(0, 1 - L(p) / L(start)), L the length of
    the shortest path from the torso's x-y position p to the goal that keeps 0.6 m from every
    wall (tasks/geodesic.py); upright = (1 + torso_zz) / 2. Standing upright at the start pays
    1/2, as the broad tasks' floor does; the rest grows linearly along the way around, to 1 at
    the goal. Episode 20 s, control timestep 0.02 s (1000 steps).
    """

    def __init__(self, layout: Layout, random: int | None = None) -> None:
        self.layout = layout
        self._goal = np.asarray(layout.goal, dtype=np.float64)
        self._path = layout.free_path()
        self._start_length = self._path.length((0.0, 0.0))
        super().__init__(random=random)

    def goal_distance(self, physics: Physics) -> float:
        return float(np.linalg.norm(physics.torso_xy() - self._goal))

    def progress(self, physics: Physics) -> float:
        """The share of the way around already done: 0 at the start (or farther), 1 at the goal."""
        return max(0.0, 1.0 - self._path.length(physics.torso_xy()) / self._start_length)

    def get_reward(self, physics: Physics) -> float:
        return upright(physics) * (1 + self.progress(physics)) / 2


def make_model(layout: Layout | None = None, floor_size: float | None = None) -> bytes:
    """The suite's quadruped arena, with `layout`'s walls and a goal marker added.

    Each wall is a static body of its own rather than a geom of the world body: MuJoCo tests
    every world geom against every moving body at every step, but prunes separate bodies in its
    broadphase, so walls away from the quadruped cost (almost) nothing: the legs' contacts
    with a wall are computed only while they are near it.
    """
    mjcf = etree.fromstring(quadruped.make_model(floor_size=floor_size))
    if layout is None:
        return etree.tostring(mjcf)
    worldbody = mjcf.find("worldbody")
    for index, (x0, x1, y0, y1) in enumerate(layout.walls):
        name = f"maze_wall_{index}"
        body = etree.SubElement(
            worldbody, "body", name=name, pos=f"{(x0 + x1) / 2} {(y0 + y1) / 2} {WALL_HEIGHT / 2}"
        )
        etree.SubElement(
            body,
            "geom",
            name=name,
            type="box",
            material="decoration",
            size=f"{(x1 - x0) / 2} {(y1 - y0) / 2} {WALL_HEIGHT / 2}",
        )
    # A site only: it is drawn, but neither collides nor adds a sensor.
    etree.SubElement(
        worldbody,
        "site",
        name="goal",
        type="cylinder",
        size=".4 .02",
        material="target",
        pos=f"{layout.goal[0]} {layout.goal[1]} .02",
    )
    return etree.tostring(mjcf)


def _environment(xml: bytes, task: _QuadrupedTask) -> control.Environment:
    physics = Physics.from_xml_string(xml, common.ASSETS)
    return control.Environment(
        physics, task, time_limit=TIME_LIMIT, control_timestep=CONTROL_TIMESTEP
    )


def run_any(seed: int | None = None) -> control.Environment:
    """`quadruped_run_any`, on the suite's run floor (100 m), seeded with `random=seed`."""
    return _environment(make_model(floor_size=TIME_LIMIT * RUN_SPEED), RunAny(random=seed))


def walk_away(seed: int | None = None, full_speed: float = WALK_SPEED) -> control.Environment:
    """`quadruped_walk_away` (or, at TROT_SPEED, `quadruped_trot_away`), on the run floor too
    (100 m), seeded with `random=seed`."""
    task = WalkAway(full_speed, random=seed)
    return _environment(make_model(floor_size=TIME_LIMIT * RUN_SPEED), task)


def trot_away(seed: int | None = None) -> control.Environment:
    """`quadruped_trot_away`: walk_away paying on up to TROT_SPEED."""
    return walk_away(seed, TROT_SPEED)


# the axes of the walk_along tasks
WALK_DIRECTIONS = {"x": ((1.0, 0.0),), "y": ((0.0, 1.0),), "xy": ((1.0, 0.0), (0.0, 1.0))}


def walk_along(axes: str, seed: int | None = None) -> control.Environment:
    """`quadruped_walk_<axes>` for axes in `WALK_DIRECTIONS`, on the run floor (100 m)."""
    task = WalkAlong(WALK_DIRECTIONS[axes], random=seed)
    return _environment(make_model(floor_size=TIME_LIMIT * RUN_SPEED), task)


def goal(layout: str, seed: int | None = None) -> control.Environment:
    """`quadruped_goal_<layout>` for a layout in `LAYOUTS`, seeded with `random=seed`."""
    spec = LAYOUTS[layout]
    return _environment(make_model(spec), Goal(spec, random=seed))


def render_layout(layout: str, width: int = 480, height: int = 360) -> np.ndarray:
    """A top-down RGB picture of `layout` with the quadruped at its start.

    Needs an offscreen OpenGL context (e.g. MUJOCO_GL=egl); docs/tasks.md shows the pictures.
    """
    spec = LAYOUTS[layout]
    physics = Physics.from_xml_string(make_model(spec), common.ASSETS)
    xs = [x for wall in spec.walls for x in wall[:2]] + [0.0, spec.goal[0]]
    ys = [y for wall in spec.walls for y in wall[2:]] + [0.0, spec.goal[1]]
    margin = 2.0  # metres of floor around the layout
    span_x, span_y = max(xs) - min(xs) + 2 * margin, max(ys) - min(ys) + 2 * margin
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = [(min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2, 0.0]
    camera.elevation = -90.0
    camera.azimuth = 90.0  # +x to the right, +y up
    # A narrow perspective from far above rather than an orthographic camera, whose extent
    # MuJoCo versions read differently: the picture is the same to the eye on any of them.
    fovy = 20.0  # degrees
    physics.model.vis.global_.fovy = fovy
    camera.distance = max(span_y, span_x * height / width) / (2 * np.tan(np.radians(fovy) / 2))
    with mujoco.Renderer(physics.model.ptr, height, width) as renderer:
        renderer.update_scene(physics.data.ptr, camera)
        return renderer.render()


if __name__ == "__main__":
    # MUJOCO_GL=egl .venv/bin/python -m skilltransfer.tasks.quadruped docs/img
    import pathlib
    import sys

    import matplotlib.pyplot as plt

    out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    for name in LAYOUTS:
        plt.imsave(out / f"quadruped_{name}.png", render_layout(name))
        print(out / f"quadruped_{name}.png")

"""benchmarks/travel.py: distance and direction figures of the quadruped travel milestones."""

import importlib.util
from pathlib import Path

import pytest

SPEC = importlib.util.spec_from_file_location(
    "travel", Path(__file__).resolve().parent.parent / "benchmarks" / "travel.py"
)
travel = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(travel)


def summary(ends):
    return {
        "final_positions": ends,
        "displacements": [(x * x + y * y) ** 0.5 for x, y in ends],
        "path_lengths": [10.0] * len(ends),
        "returns": [500.0] * len(ends),
    }


def test_ends_spread_around_the_circle_meet_the_criterion():
    ends = [[8.0, 1.0], [-1.0, 8.0], [-8.0, -1.0], [1.0, -8.0]] * 2  # one per quadrant, twice
    row = travel.travel(summary(ends))
    assert row["ends_per_quadrant"] == [2, 2, 2, 2]
    assert row["direction_resultant"] < 0.05 and row["criterion_met"]
    assert row["distance_mean"] == pytest.approx(65**0.5)


def test_one_direction_or_too_short_fails_it():
    one_way = travel.travel(summary([[9.0, 0.1 * i] for i in range(8)]))
    assert one_way["direction_resultant"] > 0.99 and not one_way["criterion_met"]
    assert one_way["ends_per_quadrant"] == [8, 0, 0, 0]
    short = travel.travel(summary([[3.0, 1.0], [-1.0, 3.0], [-3.0, -1.0], [1.0, -3.0]] * 2))
    assert short["ends_per_quadrant"] == [2, 2, 2, 2] and not short["criterion_met"]


HEADINGS_SPEC = importlib.util.spec_from_file_location(
    "travel_headings",
    Path(__file__).resolve().parent.parent / "benchmarks" / "travel_headings.py",
)
travel_headings = importlib.util.module_from_spec(HEADINGS_SPEC)
HEADINGS_SPEC.loader.exec_module(travel_headings)


def test_start_yaw_fixes_the_heading_and_keeps_the_random_stream():
    import math

    from skilltransfer.envs import make_env

    fixed, free = make_env("quadruped_walk_away", seed=5), make_env("quadruped_walk_away", seed=5)
    fixed.unwrapped.task.start_yaw = math.pi / 2
    heading = fixed.reset().observation["heading"]
    assert heading == pytest.approx([0.0, 1.0], abs=1e-9)
    free.reset()
    fixed.unwrapped.task.start_yaw = None  # the next starts are the free env's
    assert fixed.reset().observation["heading"] == pytest.approx(
        free.reset().observation["heading"], abs=1e-12
    )


def test_headings_run_spreads_the_starts_and_feeds_travel(tmp_path):
    shipped = str(Path(__file__).resolve().parent.parent / "checkpoints")
    summary = travel_headings.run("quadruped-walk-away", shipped, 4, seed=0)
    assert summary["start_headings_deg"] == [0.0, 90.0, 180.0, 270.0]
    assert len(summary["final_positions"]) == 4 and len(summary["returns"]) == 4
    row = travel.travel(summary)
    assert row["episodes"] == 4
    by_quadrant = travel_headings.by_start_quadrant(summary)
    assert by_quadrant == pytest.approx(summary["displacements"])  # one start per quadrant
    assert [len(p) for p in summary["paths"]] == [101] * 4  # every 10th of 1001 positions
    assert summary["paths"][0][0] == pytest.approx([0.0, 0.0], abs=1e-6)
    travel_headings.draw(summary, tmp_path / "paths.png")
    assert (tmp_path / "paths.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_amended_rule_asks_for_3_ends_per_quadrant_and_8_m_from_every_start_quadrant():
    spread = [[9.0, 1.0], [-1.0, 9.0], [-9.0, -1.0], [1.0, -9.0]] * 3  # 3 ends per quadrant
    met = travel.travel({**summary(spread), "distance_by_start_quadrant": [9.0] * 4})
    assert met["spread_rule_met"] and met["criterion_met"]
    slow_side = travel.travel({**summary(spread), "distance_by_start_quadrant": [9, 9, 9, 7.9]})
    assert not slow_side["spread_rule_met"]
    two_each = travel.travel({**summary(spread[:8]), "distance_by_start_quadrant": [9.0] * 4})
    assert two_each["criterion_met"] and not two_each["spread_rule_met"]
    assert "spread_rule_met" not in travel.travel(summary(spread))  # random starts: old rule

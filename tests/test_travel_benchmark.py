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

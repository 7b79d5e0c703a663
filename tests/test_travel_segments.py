"""benchmarks/travel_segments.py: when within its episodes a quadruped skill travels."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SPEC = importlib.util.spec_from_file_location(
    "travel_segments", ROOT / "benchmarks" / "travel_segments.py"
)
segments = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(segments)


def test_quarters_average_each_quarter_of_the_steps_over_episodes():
    steps = np.arange(8, dtype=float)
    walk = np.stack([steps, np.full(8, 0.5), np.full(8, 0.5), np.ones(8)], axis=1)  # straight away
    circle = np.stack([np.full(8, 2.0), np.full(8, 0.5), np.zeros(8), np.zeros(8)], axis=1)
    rows = segments.quarters(np.stack([walk, circle]))
    assert [row["quarter"] for row in rows] == [1, 2, 3, 4]
    assert [row["distance_m"] for row in rows] == pytest.approx([1.25, 2.25, 3.25, 4.25])
    assert all(row["speed_m_s"] == pytest.approx(0.5) for row in rows)
    assert all(row["speed_away_m_s"] == pytest.approx(0.25) for row in rows)
    assert all(row["cos_heading_away"] == pytest.approx(0.5) for row in rows)


def test_shipped_walk_away_skill_is_measured_in_its_own_terms():
    rows = segments.segments(str(ROOT / "checkpoints" / "quadruped-walk-away" / "v2"), None, 1, 100)
    assert len(rows) == 4
    for row in rows:
        assert row["distance_m"] > 0 and -1.0 <= row["cos_heading_away"] <= 1.0
        assert row["speed_m_s"] >= abs(row["speed_away_m_s"])  # a component of the speed


def test_seen_radius_pulls_far_positions_back_along_their_direction():
    far = {"position": np.array([3.0, 4.0]), "heading": np.array([1.0, 0.0])}
    pulled = segments.seen(far, 2.0)
    assert pulled["position"] == pytest.approx([1.2, 1.6])  # radius 2, direction (0.6, 0.8)
    assert pulled["heading"] is far["heading"]
    near = {"position": np.array([0.3, -0.4])}
    assert segments.seen(near, 2.0)["position"] == pytest.approx([0.3, -0.4])
    assert segments.seen(far, None) is far

"""Permutation tests and Holm's correction, against answers counted by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skilltransfer.report import stats
from skilltransfer.report.stats import holm, sample_sd, sign_flip_test, two_sample_test


def test_sign_flip_on_one_two_three_is_two_of_eight():
    # |sum| over the 8 sign patterns of (1, 2, 3): 6, 4, 2, 0, 0, 2, 4, 6; only +-6 reach 6
    assert sign_flip_test([1, 2, 3])["p"] == pytest.approx(2 / 8)


def test_sign_flip_all_positive_five_pairs_is_two_of_thirtytwo():
    result = sign_flip_test([0.5, 1.0, 2.0, 3.0, 7.0])
    assert result["p"] == pytest.approx(2 / 32) and "exact" in result["method"]


def test_sign_flip_is_two_sided_and_counts_ties():
    assert sign_flip_test([-1, -2, -3])["p"] == pytest.approx(2 / 8)
    # (1, 1): patterns give sums 2, 0, 0, -2 -> |mean| >= 1 twice
    assert sign_flip_test([1, 1])["p"] == pytest.approx(2 / 4)
    assert sign_flip_test([0, 0, 0])["p"] == 1.0


def test_sign_flip_beyond_the_exact_limit_is_seeded_monte_carlo(monkeypatch):
    monkeypatch.setattr(stats, "EXACT_PAIRED_MAX", 3)
    monkeypatch.setattr(stats, "MONTE_CARLO_DRAWS", 20_000)
    first = sign_flip_test([1, 2, 3, 4])
    assert "Monte Carlo" in first["method"] and first == sign_flip_test([1, 2, 3, 4])
    assert first["p"] == pytest.approx(2 / 16, abs=0.01)  # the exact answer, within noise


def test_two_sample_exact_on_hand_countable_sets():
    # 20 splits of {1..6} into 3 + 3; only {1,2,3} | {4,5,6} and its mirror reach |diff| 3
    assert two_sample_test([1, 2, 3], [4, 5, 6])["p"] == pytest.approx(2 / 20)
    # 10 splits into 2 + 3: {1,2} and {4,5} both give |diff| 2.5
    assert two_sample_test([1, 2], [3, 4, 5])["p"] == pytest.approx(2 / 10)
    assert two_sample_test([1, 2, 3], [1, 2, 3])["p"] == 1.0


def test_holm_steps_down_and_keeps_the_order():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, 0.01]) == pytest.approx([0.5, 0.02])
    assert holm([0.6, 0.7]) == pytest.approx([1.0, 1.0])  # capped at 1
    adjusted = holm([0.01, math.nan, 0.02])  # an untested comparison does not count
    assert adjusted[0] == pytest.approx(0.02) and math.isnan(adjusted[1])
    assert adjusted[2] == pytest.approx(0.02)


def test_sample_sd_divides_by_n_minus_one():
    values = [1.0, 2.0, 3.0, 4.0]
    assert sample_sd(values) == pytest.approx(math.sqrt(5 / 3))  # sum of squares 5, n - 1 = 3
    assert sample_sd(values) != pytest.approx(float(np.std(values)))  # the population sd
    assert math.isnan(sample_sd([3.0]))

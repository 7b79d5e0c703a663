"""`threads: 0` resolves to the cores other processes leave free, shared by parallel jobs."""

import os

import pytest

from skilltransfer.workflows import train


def test_free_cores_is_within_the_usable_cores():
    usable = len(os.sched_getaffinity(0))
    assert 0.0 <= train.free_cores(sample_s=0.05) <= usable


@pytest.mark.parametrize(
    "free, jobs, expected", [(2.0, 1, 2), (1.4, 1, 1), (0.2, 1, 1), (2.0, 2, 1), (8.0, 3, 2)]
)
def test_default_threads_follow_the_free_cores(monkeypatch, free, jobs, expected):
    monkeypatch.setattr(train, "free_cores", lambda sample_s=0.2: free)
    assert train.default_threads(jobs) == expected


def test_free_cores_falls_back_to_all_usable_without_proc_stat(monkeypatch):
    def missing(*args, **kwargs):
        raise OSError("no /proc here")

    monkeypatch.setattr("builtins.open", missing)
    assert train.free_cores(sample_s=0.0) == len(os.sched_getaffinity(0))

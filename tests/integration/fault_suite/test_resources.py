"""The soak's figures: each process's longest life, its counts warm and last, its RSS slope."""

import pytest

from bench.faults.resources import summarise_samples


def _life(role, pid, start, seconds, rss_per_hour, threads=10):
    return [{"t": start + t, "role": role, "pid": pid, "threads": threads + (t >= seconds - 5), "open_fds": 20,
             "children": 0, "rss_mb": 100.0 + rss_per_hour * t / 3600.0} for t in range(0, seconds, 5)]


def test_the_longest_life_of_each_role_is_judged_with_its_slope():
    samples = _life("bridge", 1, 0, 100, 0.0) + _life("bridge", 2, 200, 600, 36.0) + _life("client", 3, 0, 300, 0.0)
    figures = summarise_samples(samples, warm_s=60)
    assert figures["bridge"]["lives"] == 2 and figures["bridge"]["seconds"] == 595
    assert figures["bridge"]["rss_mb"]["slope_mb_per_hour"] == pytest.approx(36.0, abs=0.5)
    assert figures["bridge"]["threads"] == {"warm": 10, "last": 11, "max": 11}
    assert figures["client"]["rss_mb"]["slope_mb_per_hour"] == 0.0 and figures["client"]["rss_mb"]["max_minus_min"] == 0

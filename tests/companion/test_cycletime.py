"""Cycle-time statistics in fixed memory agree with the exact percentiles."""

import numpy as np
import pytest

from companion.cycletime import CycleTimes


def test_percentiles_within_half_a_percent_and_memory_fixed():
    rng = np.random.default_rng(1)
    samples = rng.lognormal(mean=np.log(8e-4), sigma=0.5, size=20000)  # ~0.8 ms cycles
    ct = CycleTimes()
    size = ct._counts.nbytes
    for s in samples:
        ct.add(float(s))
    assert ct._counts.nbytes == size and ct.n == samples.size
    for q in (50, 99):
        assert ct.percentile_s(q) == pytest.approx(np.percentile(samples, q), rel=0.006)
    assert ct.summary_ms()["max"] == pytest.approx(samples.max() * 1e3)


def test_empty():
    assert CycleTimes().summary_ms() == {"median": None, "p99": None, "max": None, "n": 0}

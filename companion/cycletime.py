"""Cycle compute-time statistics in fixed memory: a log-spaced histogram, not a growing list.

The companion runs for hours; its median/p99 cycle time must not cost memory per cycle.
Bins are 0.5 % wide (1 us .. 10 s), so a reported percentile is within 0.5 % of the exact one.
"""

from __future__ import annotations

import math

import numpy as np

_LO_S, _HI_S, _RATIO = 1e-6, 10.0, 1.005
_NBINS = int(math.ceil(math.log(_HI_S / _LO_S) / math.log(_RATIO))) + 1


class CycleTimes:
    def __init__(self) -> None:
        self._counts = np.zeros(_NBINS, dtype=np.int64)
        self.n = 0
        self.max_s = 0.0

    def add(self, seconds: float) -> None:
        k = 0 if seconds <= _LO_S else min(int(math.log(seconds / _LO_S) / math.log(_RATIO)) + 1, _NBINS - 1)
        self._counts[k] += 1
        self.n += 1
        self.max_s = max(self.max_s, seconds)

    def percentile_s(self, q: float) -> float | None:
        """The ``q`` percentile (0..100) in seconds: the upper edge of the bin holding it."""
        if self.n == 0:
            return None
        rank = max(1, math.ceil(q / 100.0 * self.n))
        k = int(np.searchsorted(np.cumsum(self._counts), rank))
        return min(_LO_S * _RATIO**k, self.max_s)

    def summary_ms(self) -> dict:
        if self.n == 0:
            return {"median": None, "p99": None, "max": None, "n": 0}
        return {
            "median": self.percentile_s(50) * 1e3,
            "p99": self.percentile_s(99) * 1e3,
            "max": self.max_s * 1e3,
            "n": self.n,
        }

"""Along-track terrain map ``h(s)`` on a fixed grid, bounded memory.

Each cell keeps the count, mean and variance (Welford) of the terrain heights
that fell in it, plus the highest one seen. Cells never hit stay *unknown*
(occlusion behind a crest, dropouts): the planners must treat them as such.
The grid is a ring buffer of ``ahead_m + behind_m`` metres that follows the
vehicle: cells that fall behind ``behind_m`` are recycled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class MapWindow:
    """A copy of the map between two along-track positions (cell centres)."""

    s: np.ndarray  # m, cell centres
    h: np.ndarray  # m, mean height (nan where unknown)
    var: np.ndarray  # m^2, variance of the samples + sensor variance (inf where unknown)
    upper: np.ndarray  # m, highest sample seen (nan where unknown)
    known: np.ndarray  # bool


class TerrainMap:
    def __init__(self, cell_m: float = 0.1, ahead_m: float = 120.0, behind_m: float = 60.0):
        if cell_m <= 0 or ahead_m <= 0 or behind_m < 0:
            raise ValueError("TerrainMap: cell_m and ahead_m must be > 0, behind_m >= 0")
        self.cell_m = cell_m
        self.ahead_m = ahead_m
        self.behind_m = behind_m
        self._n = int(math.ceil((ahead_m + behind_m) / cell_m)) + 1
        self._count = np.zeros(self._n, dtype=np.int64)
        self._mean = np.full(self._n, np.nan)
        self._m2 = np.zeros(self._n)
        self._svar = np.zeros(self._n)  # mean of the samples' own variances
        self._upper = np.full(self._n, np.nan)
        self._idx = np.full(self._n, np.iinfo(np.int64).min, dtype=np.int64)  # absolute cell index held
        self._origin = 0  # absolute index of the oldest cell allowed (vehicle - behind)
        self.hits = 0
        self.rejected_out_of_window = 0

    # --- geometry -----------------------------------------------------------------------------
    def cell_of(self, s: float) -> int:
        """Absolute cell index of along-track position ``s`` (m)."""
        return int(math.floor(s / self.cell_m + 0.5))

    def centre(self, idx: int) -> float:
        return idx * self.cell_m

    def follow(self, s_vehicle: float) -> None:
        """Move the window with the vehicle: cells more than ``behind_m`` behind are dropped."""
        self._origin = max(self._origin, self.cell_of(s_vehicle - self.behind_m))

    # --- writing ------------------------------------------------------------------------------
    def add_hit(self, s: float, h: float, variance: float = 0.0) -> bool:
        """Add one terrain sample. Returns False if ``s`` is outside the map's window."""
        idx = self.cell_of(s)
        if idx < self._origin or idx >= self._origin + self._n:
            self.rejected_out_of_window += 1
            return False
        k = idx % self._n
        if self._idx[k] != idx:  # recycle the slot
            self._idx[k] = idx
            self._count[k] = 0
            self._mean[k] = 0.0
            self._m2[k] = 0.0
            self._svar[k] = 0.0
            self._upper[k] = -np.inf
        c = self._count[k] + 1
        d = h - self._mean[k]
        self._mean[k] += d / c
        self._m2[k] += d * (h - self._mean[k])
        self._svar[k] += (variance - self._svar[k]) / c
        self._upper[k] = max(self._upper[k], h)
        self._count[k] = c
        self.hits += 1
        return True

    def add_segment(
        self, s0: float, h0: float, s1: float, h1: float, variance: float = 0.0, include_start: bool = True
    ) -> None:
        """Fill the cells between two consecutive hits by linear interpolation (endpoints included).

        ``include_start=False`` skips the cell of ``(s0, h0)``: use it when chaining segments hit to
        hit, so the shared endpoint is not counted twice.
        """
        c0, c1 = self.cell_of(s0), self.cell_of(s1)
        if c0 == c1:
            self.add_hit(s1, h1, variance)
            return
        step = 1 if c1 > c0 else -1
        start = c0 if include_start else c0 + step
        for idx in range(start, c1 + step, step):
            s = self.centre(idx)
            w = (s - s0) / (s1 - s0) if s1 != s0 else 1.0
            w = min(max(w, 0.0), 1.0)
            self.add_hit(s, h0 + w * (h1 - h0), variance)

    # --- reading ------------------------------------------------------------------------------
    def window(self, s0: float, s1: float) -> MapWindow:
        """Cells whose centres lie in ``[s0, s1]``."""
        i0, i1 = self.cell_of(s0), self.cell_of(s1)
        idx = np.arange(i0, i1 + 1, dtype=np.int64)
        k = idx % self._n
        known = (self._idx[k] == idx) & (self._count[k] > 0) & (idx >= self._origin)
        h = np.where(known, self._mean[k], np.nan)
        cnt = np.maximum(self._count[k], 1)
        sample_var = np.where(self._count[k] > 1, self._m2[k] / np.maximum(cnt - 1, 1), 0.0)
        var = np.where(known, sample_var + self._svar[k], np.inf)
        upper = np.where(known, self._upper[k], np.nan)
        return MapWindow(s=idx * self.cell_m, h=h, var=var, upper=upper, known=known)

    def count_at(self, s: float) -> int:
        """Number of samples in the cell containing ``s`` (0 when unknown)."""
        idx = self.cell_of(s)
        k = idx % self._n
        if self._idx[k] != idx or idx < self._origin:
            return 0
        return int(self._count[k])

    def height_at(self, s: float) -> float | None:
        """Mean height of the cell containing ``s``, or None when unknown."""
        idx = self.cell_of(s)
        k = idx % self._n
        if self._idx[k] != idx or self._count[k] == 0 or idx < self._origin:
            return None
        return float(self._mean[k])

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self._count, self._mean, self._m2, self._svar, self._upper, self._idx))

"""Along-track terrain map ``h(s)`` on a fixed grid, bounded memory.

Each cell keeps the count, mean and variance (Welford) of the terrain heights
that fell in it, plus the highest one seen. Cells never hit stay *unknown*
(occlusion behind a crest, dropouts): the planners must treat them as such.

Free space: every beam -- a hit or a no-return -- crossed the air between the vehicle and its end,
so the ground under it is lower than the beam there. :meth:`TerrainMap.add_free` records, per cell,
the lowest beam height that crossed it (``free``, ``+inf`` where no beam crossed): an upper bound of
the ground that holds for cells never hit too (behind a crest, under a no-return).
The map holds the ``ahead_m + behind_m`` metres that follow the vehicle: cells that fall
behind ``behind_m`` are forgotten.

Storage is a sliding array of twice the window, so every read is a contiguous slice (no
wrap-around, no index arithmetic per cell): absolute cell ``i`` lives at ``i - base``. When the
window reaches the end of the array the live part is moved to the front (once every
``ahead_m + behind_m`` metres flown) and the rest cleared, so an unwritten slot is always empty.
``newest`` is the newest sample written, ``(s, h)``: where the beam's footprint was last (a segment's
last cell is its newest hit), for the look-ahead decision (:mod:`companion.terrain.lookahead`).
The per-cell arrays are kept in their read form -- mean ``nan``, variance ``inf``, highest
``-inf`` where unknown -- so the readers copy slices instead of masking them.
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
    free: np.ndarray | None = None  # m, free-space upper bound of the ground (inf where no beam crossed)


VAR_FLOOR_M2 = 1e-6  # m^2: a sample's variance below this weighs as this (a weighted map's 0-variance hit)


class TerrainMap:
    def __init__(
        self, cell_m: float = 0.1, ahead_m: float = 120.0, behind_m: float = 60.0, weighted: bool = False
    ):
        """``weighted``: a cell's mean weighs each sample by the inverse of its own variance (several
        rangefinders of different noise in one map: ``companion.filter.fusion``); False: every sample the
        same (one beam, as always)."""
        if cell_m <= 0 or ahead_m <= 0 or behind_m < 0:
            raise ValueError("TerrainMap: cell_m and ahead_m must be > 0, behind_m >= 0")
        self.cell_m = cell_m
        self.ahead_m = ahead_m
        self.behind_m = behind_m
        self._n = int(math.ceil((ahead_m + behind_m) / cell_m)) + 1  # cells in the window
        size = 2 * self._n
        self._count = np.zeros(size, dtype=np.int64)
        self._mean = np.full(size, np.nan)  # nan = unknown
        self._m2 = np.zeros(size)
        self._svar = np.zeros(size)  # mean of the samples' own variances
        self._var = np.full(size, np.inf)  # sample variance + svar; inf = unknown
        self._upper = np.full(size, -np.inf)  # -inf = unknown
        self._free = np.full(size, np.inf)  # inf = no beam crossed the cell
        self.weighted = weighted
        self._wsum = np.zeros(size) if weighted else None  # sum of the samples' weights (1 / variance)
        self._base = 0  # absolute cell index held at array position 0
        self._origin = 0  # absolute index of the oldest cell allowed (vehicle - behind)
        self.hits = 0
        self.rejected_out_of_window = 0
        self.newest: tuple[float, float] | None = None  # (s, h) of the newest sample written

    # --- geometry -----------------------------------------------------------------------------
    def cell_of(self, s: float) -> int:
        """Absolute cell index of along-track position ``s`` (m)."""
        return int(math.floor(s / self.cell_m + 0.5))

    def centre(self, idx: int) -> float:
        return idx * self.cell_m

    def follow(self, s_vehicle: float) -> None:
        """Move the window with the vehicle: cells more than ``behind_m`` behind are dropped."""
        origin = int(math.floor((s_vehicle - self.behind_m) / self.cell_m + 0.5))
        if origin > self._origin:
            self._origin = origin
            if origin + self._n > self._base + 2 * self._n:
                self._slide()

    def _slide(self) -> None:
        """Move the live window ``[origin, origin + n)`` to the front of the arrays, clear the rest."""
        shift = self._origin - self._base
        n2 = 2 * self._n
        keep = max(n2 - shift, 0)
        for arr, empty in self._arrays():
            if keep:
                arr[:keep] = arr[shift:]
            arr[keep:] = empty
        self._base = self._origin

    def _arrays(self) -> tuple:
        """Every per-cell array with the value of a cell nothing is known about."""
        out = (
            (self._count, 0),
            (self._mean, np.nan),
            (self._m2, 0.0),
            (self._svar, 0.0),
            (self._var, np.inf),
            (self._upper, -np.inf),
            (self._free, np.inf),
        )
        return out if self._wsum is None else (*out, (self._wsum, 0.0))

    def restart(self, s_vehicle: float) -> tuple[int, int]:
        """Forget every cell (the track frame changed: a mission's next leg) and start the window at the
        vehicle's ``s``; returns the absolute cells ``(i0, i1)`` it holds now, both included."""
        self._base = self._origin = int(math.floor((s_vehicle - self.behind_m) / self.cell_m + 0.5))
        self._slide_to_empty()
        self.newest = None
        return self._origin, self._origin + self._n - 1

    def _slide_to_empty(self) -> None:
        for arr, empty in self._arrays():
            arr[:] = empty

    def load(self, i0: int, count, mean, var, upper, free) -> int:
        """Cells ``i0, i0 + 1, ...`` (inside the window) known from elsewhere (the 2-D map along a new leg):
        each cell with ``count > 0`` takes its count, mean, variance (as the samples' own variance) and
        highest; every cell its free-space bound. Returns the cells made known."""
        a = i0 - self._base
        m = len(count)
        if a < 0 or a + m > self._count.size:
            raise ValueError(f"TerrainMap.load: cells {i0}..{i0 + m - 1} are outside the window")
        sl = slice(a, a + m)
        k = np.asarray(count) > 0
        self._count[sl] = np.where(k, count, 0)
        self._mean[sl] = np.where(k, mean, np.nan)
        self._m2[sl] = 0.0
        self._svar[sl] = np.where(k, var, 0.0)
        self._var[sl] = np.where(k, var, np.inf)
        self._upper[sl] = np.where(k, upper, -np.inf)
        np.minimum(self._free[sl], free, out=self._free[sl])
        if self._wsum is not None:
            self._wsum[sl] = np.where(k, np.asarray(count) / np.maximum(var, VAR_FLOOR_M2), 0.0)
        return int(k.sum())

    # --- writing ------------------------------------------------------------------------------
    def add_hit(self, s: float, h: float, variance: float = 0.0) -> bool:
        """Add one terrain sample. Returns False if ``s`` is outside the map's window."""
        idx = int(math.floor(s / self.cell_m + 0.5))
        if idx < self._origin or idx >= self._origin + self._n:
            self.rejected_out_of_window += 1
            return False
        k = idx - self._base
        if self._wsum is not None:
            return self._add_weighted(k, s, h, variance)
        c0 = int(self._count[k])
        if c0 == 0:
            mean = m2 = svar = 0.0
            upper = -math.inf
        else:
            mean, m2, svar = float(self._mean[k]), float(self._m2[k]), float(self._svar[k])
            upper = float(self._upper[k])
        c = c0 + 1
        d = h - mean
        mean += d / c
        m2 += d * (h - mean)
        svar += (variance - svar) / c
        self._count[k] = c
        self._mean[k] = mean
        self._m2[k] = m2
        self._svar[k] = svar
        self._var[k] = (m2 / (c - 1) if c > 1 else 0.0) + svar
        self._upper[k] = max(upper, h)
        self.hits += 1
        self.newest = (s, h)
        return True

    def _add_weighted(self, k: int, s: float, h: float, variance: float) -> bool:
        """``add_hit`` of a weighted map: West's weighted Welford update, weight 1 / variance. The spread
        term is the weighted sample variance (``m2 / W x c / (c - 1)``: with equal weights the unweighted
        one, exactly as ``add_hit``'s)."""
        w = 1.0 / max(variance, VAR_FLOOR_M2)
        c0 = int(self._count[k])
        if c0 == 0:
            mean = m2 = svar = wsum = 0.0
            upper = -math.inf
        else:
            mean, m2, svar = float(self._mean[k]), float(self._m2[k]), float(self._svar[k])
            wsum, upper = float(self._wsum[k]), float(self._upper[k])
        c = c0 + 1
        wsum += w
        d = h - mean
        mean += d * w / wsum
        m2 += w * d * (h - mean)
        svar += (variance - svar) / c
        self._count[k] = c
        self._mean[k] = mean
        self._m2[k] = m2
        self._svar[k] = svar
        self._wsum[k] = wsum
        self._var[k] = (m2 / wsum * c / (c - 1) if c > 1 else 0.0) + svar
        self._upper[k] = max(upper, h)
        self.hits += 1
        self.newest = (s, h)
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
        cell = self.cell_m
        for idx in range(start, c1 + step, step):
            s = idx * cell
            w = (s - s0) / (s1 - s0) if s1 != s0 else 1.0
            w = min(max(w, 0.0), 1.0)
            self.add_hit(s, h0 + w * (h1 - h0), variance)

    def add_free(self, s0: float, z0: float, s1: float, z1: float) -> int:
        """The straight beam from ``(s0, z0)`` to ``(s1, z1)`` (along track, height; ``s1 >= s0``) crossed
        free air: each cell it crosses gets the bound ``free <= the beam's lowest height over the cell``.
        Cells outside the window are skipped. Returns the number of cells bounded."""
        if not s1 > s0:
            return 0
        cell = self.cell_m
        i0, i1 = self.cell_of(s0), self.cell_of(s1)
        lo, hi = max(i0, self._origin), min(i1, self._origin + self._n - 1)
        if hi < lo:
            return 0
        slope = (z1 - z0) / (s1 - s0)
        # the beam's lowest height over a cell is at the cell edge it reaches last (clipped to the beam):
        # z0 + slope * (clip(edge, s0, s1) - s0), in place in one array (the same operations, so the same
        # bits: tests/companion/test_terrain_map_free.py; 18 -> 13 us for a 40 m beam, ~3200 a flight)
        edge = np.arange(lo, hi + 1) * cell
        edge += 0.5 * cell if slope < 0 else -0.5 * cell
        np.maximum(edge, s0, out=edge)
        np.minimum(edge, s1, out=edge)
        edge -= s0
        edge *= slope
        edge += z0
        a, b = lo - self._base, hi + 1 - self._base
        free = self._free[a:b]
        np.minimum(free, edge, out=free)
        return b - a

    # --- reading ------------------------------------------------------------------------------
    def _span(self, i0: int, i1: int) -> tuple[int, int]:
        """Array positions ``[a, b)`` of the cells of ``[i0, i1]`` that are inside the window."""
        lo = max(i0, self._origin)
        hi = min(i1, self._origin + self._n - 1)
        if hi < lo:
            return 0, 0
        return lo - self._base, hi + 1 - self._base

    def window(self, s0: float, s1: float) -> MapWindow:
        """Cells whose centres lie in ``[s0, s1]``."""
        return self.window_cells(self.cell_of(s0), self.cell_of(s1))

    def window_cells(self, i0: int, i1: int) -> MapWindow:
        """Cells ``i0 .. i1`` (absolute indices, both included)."""
        s = np.arange(i0, i1 + 1, dtype=np.int64) * self.cell_m
        a, b = self._span(i0, i1)
        if b - a == s.size:  # the whole window is inside the map: copies of slices
            h = self._mean[a:b].copy()
            var = self._var[a:b].copy()
            known = self._count[a:b] > 0
            upper = self._upper[a:b].copy()
            upper[~known] = np.nan
            return MapWindow(s=s, h=h, var=var, upper=upper, known=known, free=self._free[a:b].copy())
        m = max(s.size, 0)
        h, var, upper = np.full(m, np.nan), np.full(m, np.inf), np.full(m, np.nan)
        free = np.full(m, np.inf)
        known = np.zeros(m, dtype=bool)
        if b > a:
            j = a + self._base - i0  # output position of array position a
            sl = slice(j, j + b - a)
            known[sl] = self._count[a:b] > 0
            h[sl] = self._mean[a:b]
            var[sl] = self._var[a:b]
            upper[sl] = np.where(known[sl], self._upper[a:b], np.nan)
            free[sl] = self._free[a:b]
        return MapWindow(s=s, h=h, var=var, upper=upper, known=known, free=free)

    def raw_cells(self, i0: int, i1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Views ``(mean, highest, count)`` of cells ``i0 .. i1`` -- mean nan and highest -inf where
        unknown (count 0) -- or None unless all of them are inside the map's window.

        No copies, for hot readers that reduce them at once: do not write to them; they are valid
        until the next write or follow().
        """
        a, b = self._span(i0, i1)
        if b - a != i1 - i0 + 1:
            return None
        return self._mean[a:b], self._upper[a:b], self._count[a:b]

    def free_cells(self, i0: int, i1: int) -> np.ndarray | None:
        """View of the free-space bounds of cells ``i0 .. i1`` (``inf`` where no beam crossed), or None
        unless all of them are inside the window (as :meth:`raw_cells`; do not write to it)."""
        a, b = self._span(i0, i1)
        if b - a != i1 - i0 + 1:
            return None
        return self._free[a:b]

    def heights_cells(self, i0: int, i1: int) -> np.ndarray:
        """Mean heights of cells ``i0 .. i1`` (a copy; nan where unknown): ``window_cells(i0, i1).h``."""
        a, b = self._span(i0, i1)
        if b - a == i1 - i0 + 1:
            return self._mean[a:b].copy()
        return self.window_cells(i0, i1).h

    def highest(self, s0: float, s1: float) -> float | None:
        """Highest sample seen in the known cells with centres in ``[s0, s1]``; None if none is known."""
        a, b = self._span(self.cell_of(s0), self.cell_of(s1))
        if b <= a:
            return None
        v = float(self._upper[a:b].max())
        return None if v == -math.inf else v

    def mean_range(self, s0: float, s1: float) -> tuple[float, float] | None:
        """(lowest, highest) cell mean over the known cells with centres in ``[s0, s1]``; None if none."""
        a, b = self._span(self.cell_of(s0), self.cell_of(s1))
        if b <= a:
            return None
        hs = [v for v in self._mean[a:b].tolist() if v == v]  # nan (unknown) != nan
        if not hs:
            return None
        return min(hs), max(hs)

    def lowest_known(self) -> float | None:
        """The lowest cell mean of the known cells in the whole window; None if none is known."""
        known = self._count > 0
        return float(self._mean[known].min()) if known.any() else None

    def mean_height(self, s0: float, s1: float) -> float | None:
        """Mean of the known cells' means with centres in ``[s0, s1]``; None if none is known."""
        a, b = self._span(self.cell_of(s0), self.cell_of(s1))
        if b <= a:
            return None
        known = self._count[a:b] > 0
        return float(self._mean[a:b][known].mean()) if known.any() else None

    def known_span(self, s0: float, s1: float) -> bool:
        """Whether every cell with its centre in ``[s0, s1]`` (at least the cell of ``s0``) has been hit."""
        i0 = self.cell_of(s0)
        i1 = max(i0, self.cell_of(s1))
        a, b = self._span(i0, i1)
        return b - a == i1 - i0 + 1 and bool(self._count[a:b].all())

    def count_at(self, s: float) -> int:
        """Number of samples in the cell containing ``s`` (0 when unknown)."""
        i = self.cell_of(s)
        a, b = self._span(i, i)
        return int(self._count[a]) if b > a else 0

    def height_at(self, s: float) -> float | None:
        """Mean height of the cell containing ``s``, or None when unknown."""
        i = self.cell_of(s)
        a, b = self._span(i, i)
        if b <= a or self._count[a] == 0:
            return None
        return float(self._mean[a])

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a, _ in self._arrays())

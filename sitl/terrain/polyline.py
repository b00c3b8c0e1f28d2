"""Terrain as a polyline ``h(x)`` with exact heights and an exact first-hit ray cast.

Vertical faces are two vertices with the same x. Before the first vertex the terrain continues flat at the
first height, beyond the last at the last height (two far-away vertices are added internally for that).
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right

import numpy as np

_FAR_M = 1.0e7  # m, the flat continuation is modelled by vertices this far beyond the ends
_S_EPS = 1e-9  # segment parameter tolerance: a beam through a vertex hits it (no leak between segments)
_T_EPS = 1e-9  # m, distance tolerance at the beam's ends
_COLLINEAR_EPS = 1e-12  # m, a segment this close to the beam line (and parallel) overlaps it
_NUMPY_MIN_SEGMENTS = 64  # below this many candidate segments a plain loop beats numpy's call overhead


class Terrain:
    """Elevation profile along track: vertices ``xs`` [m] (non-decreasing) and heights ``hs`` [m]."""

    def __init__(self, xs, hs, name: str = "custom", params: dict | None = None):
        xs = np.asarray(xs, dtype=float)
        hs = np.asarray(hs, dtype=float)
        if xs.ndim != 1 or xs.shape != hs.shape:
            raise ValueError(f"terrain {name!r}: xs and hs must be 1-D of equal length")
        if len(xs) < 2:
            raise ValueError(f"terrain {name!r}: needs at least 2 vertices, got {len(xs)}")
        if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(hs))):
            raise ValueError(f"terrain {name!r}: vertices must be finite")
        bad = np.flatnonzero(np.diff(xs) < 0)
        if len(bad):
            i = int(bad[0])
            raise ValueError(f"terrain {name!r}: xs decreases at vertex {i + 1} ({xs[i]} -> {xs[i + 1]})")
        self.xs = xs
        self.hs = hs
        self.xs.setflags(write=False)
        self.hs.setflags(write=False)
        self.name = name
        self.params = dict(params or {})
        ext_x = np.concatenate(([min(xs[0], -_FAR_M) - 1.0], xs, [max(xs[-1], _FAR_M) + 1.0]))
        ext_h = np.concatenate(([hs[0]], hs, [hs[-1]]))
        self._xa, self._ha = ext_x, ext_h
        self._xl, self._hl = ext_x.tolist(), ext_h.tolist()
        self._sx, self._sh = np.diff(ext_x), np.diff(ext_h)  # segment vectors
        self._hmin, self._hmax = float(hs.min()), float(hs.max())
        # Highest vertex sharing each vertex's x: the height *at* a vertical face is its higher side.
        left = np.searchsorted(ext_x, ext_x, "left")
        right = np.searchsorted(ext_x, ext_x, "right")
        fmax = ext_h.copy()
        for i in np.flatnonzero(right - left > 1):
            fmax[i] = ext_h[left[i] : right[i]].max()
        self._fmax = fmax
        self._fmaxl = fmax.tolist()

    def __repr__(self) -> str:
        return f"Terrain({self.name!r}, {len(self.xs)} vertices, x {self.xs[0]:g}..{self.xs[-1]:g} m)"

    @property
    def x_end(self) -> float:
        """Last vertex [m]; the terrain is flat beyond it."""
        return float(self.xs[-1])

    def height(self, x: float) -> float:
        """Elevation [m] at ``x`` [m]; at a vertical face, the higher side."""
        xl = self._xl
        i = bisect_left(xl, x)
        if i < len(xl) and xl[i] == x:
            return self._fmaxl[i]
        if i <= 0:
            return self._hl[0]
        if i >= len(xl):
            return self._hl[-1]
        x0, x1 = xl[i - 1], xl[i]
        h0, h1 = self._hl[i - 1], self._hl[i]
        return h0 + (x - x0) * (h1 - h0) / (x1 - x0)

    def heights(self, xs) -> np.ndarray:
        """Vectorised ``height`` over an array of x [m]."""
        q = np.asarray(xs, dtype=float)
        xa, ha = self._xa, self._ha
        left = np.searchsorted(xa, q, "left")
        right = np.searchsorted(xa, q, "right")
        j = np.clip(right, 1, len(xa) - 1)
        x0, x1, h0, h1 = xa[j - 1], xa[j], ha[j - 1], ha[j]
        with np.errstate(invalid="ignore", divide="ignore"):
            out = h0 + (np.clip(q, xa[0], xa[-1]) - x0) * (h1 - h0) / (x1 - x0)
        on_vertex = right > left
        out = np.where(on_vertex, self._fmax[np.minimum(left, len(xa) - 1)], out)
        return out

    def raycast(self, ox: float, oalt: float, dx: float, dup: float, max_range: float) -> float | None:
        """Distance [m] along the unit direction ``(dx, dup)`` from ``(ox, oalt)`` to the first point of the
        polyline (vertical faces included), or None if there is none within ``max_range`` [m]."""
        if not max_range > 0.0:
            return None
        if abs(dx * dx + dup * dup - 1.0) > 1e-6:
            raise ValueError(f"raycast: direction ({dx}, {dup}) is not a unit vector")
        # Only the part of the beam between the terrain's lowest and highest altitude can hit it.
        t0, t1 = 0.0, max_range
        if dup != 0.0:
            ta, tb = (self._hmin - oalt) / dup, (self._hmax - oalt) / dup
            if ta > tb:
                ta, tb = tb, ta
            t0, t1 = max(t0, ta - _T_EPS), min(t1, tb + _T_EPS)
            if t0 > t1:
                return None
        elif not self._hmin <= oalt <= self._hmax:
            return None
        sx0, ex = ox + dx * t0, ox + dx * t1
        xmin, xmax = (sx0, ex) if ex >= sx0 else (ex, sx0)
        xl = self._xl
        lo = max(bisect_left(xl, xmin) - 1, 0)
        hi = min(bisect_right(xl, xmax), len(xl) - 1)
        if hi - lo >= _NUMPY_MIN_SEGMENTS:
            return self._raycast_numpy(lo, hi, ox, oalt, dx, dup, max_range)
        hl = self._hl
        best = math.inf
        for k in range(lo, hi):
            ax, ah = xl[k], hl[k]
            sx, sh = xl[k + 1] - ax, hl[k + 1] - ah
            rx, rh = ax - ox, ah - oalt
            den = dx * sh - dup * sx
            cross_rd = rx * dup - rh * dx
            if den != 0.0:
                s = cross_rd / den
                if s < -_S_EPS or s > 1.0 + _S_EPS:
                    continue
                t = (rx * sh - rh * sx) / den
            elif abs(cross_rd) <= _COLLINEAR_EPS:
                ta = rx * dx + rh * dup
                tb = ta + sx * dx + sh * dup
                if max(ta, tb) < -_T_EPS:
                    continue
                t = max(min(ta, tb), 0.0)
            else:
                continue
            if -_T_EPS <= t < best and t <= max_range + _T_EPS:
                best = t
        if best == math.inf:
            return None
        return max(best, 0.0)

    def _raycast_numpy(self, lo, hi, ox, oalt, dx, dup, max_range):
        sx = self._sx[lo:hi]
        sh = self._sh[lo:hi]
        rx = self._xa[lo:hi] - ox
        rh = self._ha[lo:hi] - oalt
        den = dx * sh - dup * sx
        cross_rd = rx * dup - rh * dx
        with np.errstate(invalid="ignore", divide="ignore"):
            s = cross_rd / den
            t = (rx * sh - rh * sx) / den
        ok = (s >= -_S_EPS) & (s <= 1.0 + _S_EPS) & (t >= -_T_EPS)  # den == 0 gives inf/nan: not ok
        best = float(t[ok].min()) if ok.any() else math.inf
        parallel = den == 0.0
        if parallel.any():
            coll = parallel & (np.abs(cross_rd) <= _COLLINEAR_EPS)
            if coll.any():
                ta = rx[coll] * dx + rh[coll] * dup
                tb = ta + sx[coll] * dx + sh[coll] * dup
                reach = np.maximum(ta, tb) >= -_T_EPS
                if reach.any():
                    best = min(best, float(np.maximum(np.minimum(ta, tb), 0.0)[reach].min()))
        if best > max_range + _T_EPS:
            return None
        return max(best, 0.0)

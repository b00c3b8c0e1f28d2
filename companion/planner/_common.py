"""Helpers shared by the planners: reading D(s) = h(s) + c* off the map, unknown cells."""

from __future__ import annotations

import numpy as np

from companion.terrain import MapWindow, TerrainMap


def cells_ahead(terrain: TerrainMap, x: float, n_ahead: int, n_behind: int = 0) -> MapWindow:
    """The map from ``n_behind`` cells behind the vehicle's cell to ``n_ahead`` cells ahead of it.

    Built from cell indices, so the window always has ``n_behind + n_ahead + 1`` cells whatever
    the floating-point value of ``x``.
    """
    i0 = terrain.cell_of(x)
    return terrain.window_cells(i0 - n_behind, i0 + n_ahead)


def heights_ahead(terrain: TerrainMap, x: float, n_ahead: int, n_behind: int = 0) -> np.ndarray:
    """``cells_ahead(...).h`` alone (nan where unknown), for planners that need no more."""
    i0 = terrain.cell_of(x)
    return terrain.heights_cells(i0 - n_behind, i0 + n_ahead)


def fill_unknown(h: np.ndarray, known: np.ndarray) -> np.ndarray | None:
    """``h`` with each unknown cell replaced by the nearest known cell behind it (else ahead).

    Returns None when no cell is known.
    """
    if known.all() and known.size:
        return h
    if not known.any():
        return None
    idx = np.arange(h.size)
    behind = np.maximum.accumulate(np.where(known, idx, -1))
    first = int(np.argmax(known))
    src = np.where(behind >= 0, behind, first)
    return h[src]


def propagate(
    p: float, v: float, accels: np.ndarray, dt: float, elapsed: float
) -> tuple[float, float, float]:
    """Position, rate and current acceleration after ``elapsed`` s of a piecewise-constant
    acceleration profile (``accels[k]`` over ``[k dt, (k+1) dt)``; held after the last knot)."""
    left = max(elapsed, 0.0)
    a = float(accels[0]) if accels.size else 0.0
    for a_k in accels:
        a = float(a_k)
        step = min(left, dt)
        p += v * step + 0.5 * a * step * step
        v += a * step
        left -= step
        if left <= 1e-12:
            return p, v, a
    p += v * left + 0.5 * a * left * left  # past the horizon: hold the last acceleration's end
    v += a * left
    return p, v, a


class ReferenceAnchor:
    """Where the next plan starts: the previous plan at the new time (a smooth reference the
    controller tracks), or the vehicle's state on the first call and whenever the vehicle has
    drifted more than ``max_alt_err_m`` / ``max_rate_err_mps`` from the reference.

    Starting each plan from the vehicle instead makes the planner part of the feedback loop: the
    next-step reference is then always within centimetres of the vehicle and an altitude
    controller tracking it barely moves (B.1 case 4 already feeds its previous output back).
    """

    def __init__(self, mode: str = "plan", max_alt_err_m: float = 3.0, max_rate_err_mps: float = 3.0):
        if mode not in ("plan", "state"):
            raise ValueError(f"planner init must be 'plan' or 'state', got {mode!r}")
        self.mode = mode
        self.max_alt_err_m = max_alt_err_m
        self.max_rate_err_mps = max_rate_err_mps
        self.reset()

    def reset(self) -> None:
        self._t: float | None = None
        self._p = self._v = 0.0
        self._acc = np.zeros(0)
        self._dt = 0.0
        self.reanchored = 0

    def start(self, t: float, alt: float, vz: float) -> tuple[float, float, float, bool]:
        """(alt, rate, previous acceleration, anchored_on_state) the plan at ``t`` starts from."""
        if self.mode == "plan" and self._t is not None:
            p, v, a = propagate(self._p, self._v, self._acc, self._dt, t - self._t)
            if abs(p - alt) <= self.max_alt_err_m and abs(v - vz) <= self.max_rate_err_mps:
                return p, v, a, False
            self.reanchored += 1
        return alt, vz, 0.0, True

    def at(self, t: float) -> tuple[float, float, float]:
        """(alt, rate, acceleration) of the committed plan at ``t`` (after a ``commit``)."""
        return propagate(self._p, self._v, self._acc, self._dt, t - self._t)

    def commit(self, t: float, p0: float, v0: float, accels: np.ndarray, dt: float) -> None:
        self._t, self._p, self._v, self._acc, self._dt = t, p0, v0, np.asarray(accels, dtype=float), dt

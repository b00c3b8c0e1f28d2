"""``cubic``: the thesis cubic-spline planner (Sec. 3.3, Appendix B.1 ``PathMode`` case 2).

B.1: ``horizon0 = 25`` cells (2.5 m); knots at the vehicle ``(x, alt)`` and at the cells
``i + 25``, ``round(i + 37.5) = i + 38`` and ``i + 50`` ahead (2.5, 3.8 and 5.0 m) with the
desired altitude D = h + c* there; ``interp1(..., 'cubic')`` -- in Matlab that is the
shape-preserving piecewise cubic Hermite (pchip), here ``scipy.interpolate.PchipInterpolator``;
evaluated on ``x:1:x_5`` (1 m grid) and the command is ``yspline(3)``, the value 2 m ahead.
:func:`pchip` is scipy's ``PchipInterpolator`` (same formulas, same operation order) for our
handful of knots in plain Python: building the scipy object costs ~0.2 ms, more than the rest
of the cycle.

Deviations: B.1's knot abscissae are the recorded hit positions ``Xa`` of those cells (within a
cell of the centres we use). An unknown knot cell takes the nearest known cell behind it (else
ahead) between the vehicle and 5 m; with none known the plan holds the current altitude.
``climb_ref`` = 0. The profile is the 1 m grid and its values.
"""

from __future__ import annotations

from bisect import bisect_right

import numpy as np

from companion.messages import Plan, VehicleState
from companion.planner._common import fill_unknown, heights_ahead
from companion.planner.base import PLANNERS, PlannerContext
from companion.terrain import TerrainMap


def _sign(v: float) -> int:
    return (v > 0.0) - (v < 0.0)


def _pchip_edge(h0: float, h1: float, m0: float, m1: float) -> float:
    """One-sided three-point end slope, shape-preserving (scipy's ``PchipInterpolator._edge_case``)."""
    d = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    if _sign(d) != _sign(m0):
        return 0.0
    if _sign(m0) != _sign(m1) and abs(d) > 3.0 * abs(m0):
        return 3.0 * m0
    return d


def pchip(xk, yk, xs) -> list[float]:
    """Shape-preserving piecewise cubic Hermite interpolation (Matlab ``pchip``, scipy's
    ``PchipInterpolator(xk, yk, extrapolate=True)(xs)``) through strictly increasing ``xk``."""
    x = [float(v) for v in xk]
    y = [float(v) for v in yk]
    n = len(x)
    if n < 2:
        raise ValueError(f"pchip: need at least 2 knots, got {n}")
    hk = [x[i + 1] - x[i] for i in range(n - 1)]
    if min(hk) <= 0.0:
        raise ValueError("pchip: knots must be strictly increasing")
    mk = [(y[i + 1] - y[i]) / hk[i] for i in range(n - 1)]
    if n == 2:
        dk = [mk[0], mk[0]]
    else:
        dk = [0.0] * n
        for i in range(n - 2):
            m0, m1 = mk[i], mk[i + 1]
            if _sign(m1) != _sign(m0) or m1 == 0 or m0 == 0:
                continue
            w1 = 2 * hk[i + 1] + hk[i]
            w2 = hk[i + 1] + 2 * hk[i]
            dk[i + 1] = 1.0 / ((w1 / m0 + w2 / m1) / (w1 + w2))  # weighted harmonic mean
        dk[0] = _pchip_edge(hk[0], hk[1], mk[0], mk[1])
        dk[-1] = _pchip_edge(hk[-1], hk[-2], mk[-1], mk[-2])
    # power-basis coefficients per interval, as scipy's CubicHermiteSpline / PPoly
    coef = []
    for i in range(n - 1):
        dx, slope = hk[i], mk[i]
        t = (dk[i] + dk[i + 1] - 2 * slope) / dx
        coef.append((t / dx, (slope - dk[i]) / dx - t, dk[i], y[i]))
    out = []
    last = n - 2
    for xv in xs:
        xv = float(xv)
        i = min(max(bisect_right(x, xv) - 1, 0), last)  # [x_i, x_i+1), the ends extrapolated
        c0, c1, c2, c3 = coef[i]
        s = xv - x[i]
        ss = s * s
        out.append(c3 + c2 * s + c1 * ss + c0 * (ss * s))
    return out


def matlab_round(v: float) -> int:
    """Matlab ``round``: halves away from zero (Python's rounds halves to even)."""
    return int(np.floor(abs(v) + 0.5) * np.sign(v))


class _SplinePlanner:
    name = ""
    knot_cells: tuple[int, ...] = ()

    def __init__(self, ctx: PlannerContext | None = None, action_m: float = 2.0, grid_m: float = 1.0):
        self.ctx = ctx or PlannerContext()
        self.action_m = action_m
        self.grid_m = grid_m

    def reset(self) -> None:
        pass

    def interpolate(self, xk: np.ndarray, yk: np.ndarray, xs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def plan(self, t: float, state: VehicleState, terrain: TerrainMap) -> Plan:
        far = self.knot_cells[-1]
        h = heights_ahead(terrain, state.x, far)
        h = fill_unknown(h, h == h)  # nan (unknown) != nan
        if h is None:
            return Plan(t=t, alt_ref=state.alt, speed_ref=self.ctx.speed_mps, planner=self.name)
        knots = list(self.knot_cells)
        i0, cell = terrain.cell_of(state.x), terrain.cell_m
        xk = [state.x, *[(i0 + k) * cell for k in knots]]  # the cell centres, as TerrainMap.window
        yk = [state.alt, *(h[knots] + self.ctx.clearance_m).tolist()]
        xs = np.arange(state.x, xk[-1] + 1e-9, self.grid_m)
        ys = self.interpolate(xk, yk, [*xs.tolist(), state.x + self.action_m])
        alt_ref = float(ys[-1])
        ys = np.asarray(ys[:-1], dtype=float)
        return Plan(
            t=t, alt_ref=alt_ref, climb_ref=0.0, speed_ref=self.ctx.speed_mps, s=xs, alt=ys, planner=self.name
        )


@PLANNERS.register("cubic", "thesis cubic spline (pchip) through 2.5/3.8/5 m, command 2 m ahead (B.1 case 2)")
class CubicPlanner(_SplinePlanner):
    """Thesis cubic spline (B.1 case 2)."""

    name = "cubic"
    knot_cells = (25, matlab_round(25 + 12.5), 50)

    def interpolate(self, xk, yk, xs) -> np.ndarray:
        return np.array(pchip(xk, yk, xs))

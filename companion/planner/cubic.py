"""``cubic``: the thesis cubic-spline planner (Sec. 3.3, Appendix B.1 ``PathMode`` case 2).

B.1: ``horizon0 = 25`` cells (2.5 m); knots at the vehicle ``(x, alt)`` and at the cells
``i + 25``, ``round(i + 37.5) = i + 38`` and ``i + 50`` ahead (2.5, 3.8 and 5.0 m) with the
desired altitude D = h + c* there; ``interp1(..., 'cubic')`` -- in Matlab that is the
shape-preserving piecewise cubic Hermite (pchip), here ``scipy.interpolate.PchipInterpolator``;
evaluated on ``x:1:x_5`` (1 m grid) and the command is ``yspline(3)``, the value 2 m ahead.

Deviations: B.1's knot abscissae are the recorded hit positions ``Xa`` of those cells (within a
cell of the centres we use). An unknown knot cell takes the nearest known cell behind it (else
ahead) between the vehicle and 5 m; with none known the plan holds the current altitude.
``climb_ref`` = 0. The profile is the 1 m grid and its values.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from companion.messages import Plan, VehicleState
from companion.planner._common import cells_ahead, fill_unknown
from companion.planner.base import PLANNERS, PlannerContext
from companion.terrain import TerrainMap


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
        win = cells_ahead(terrain, state.x, far)
        h = fill_unknown(win.h, win.known)
        if h is None:
            return Plan(t=t, alt_ref=state.alt, speed_ref=self.ctx.speed_mps, planner=self.name)
        xk = np.concatenate([[state.x], win.s[list(self.knot_cells)]])
        yk = np.concatenate([[state.alt], h[list(self.knot_cells)] + self.ctx.clearance_m])
        xs = np.arange(state.x, xk[-1] + 1e-9, self.grid_m)
        ys = self.interpolate(xk, yk, np.append(xs, state.x + self.action_m))
        alt_ref = float(ys[-1])
        ys = ys[:-1]
        return Plan(
            t=t, alt_ref=alt_ref, climb_ref=0.0, speed_ref=self.ctx.speed_mps, s=xs, alt=ys, planner=self.name
        )


@PLANNERS.register("cubic", "thesis cubic spline (pchip) through 2.5/3.8/5 m, command 2 m ahead (B.1 case 2)")
class CubicPlanner(_SplinePlanner):
    """Thesis cubic spline (B.1 case 2)."""

    name = "cubic"
    knot_cells = (25, matlab_round(25 + 12.5), 50)

    def interpolate(self, xk: np.ndarray, yk: np.ndarray, xs: np.ndarray) -> np.ndarray:
        return PchipInterpolator(xk, yk, extrapolate=True)(xs)

"""``none``: the traditional reactive method (Appendix B.1 ``PathMode`` case 5, "No Path").

B.1: ``ZZ(i) = Zd(i)`` -- the desired altitude D = h + c* of the vehicle's own cell: follow the
terrain right below, no look-ahead. With a beam tilt of 0 this is the thesis's "vertical sensor".

Deviation: the vehicle's cell may not be hit yet (a vertical beam samples the cell it was over at
the last reading); we take the nearest known cell up to 1 m behind, else hold the previous
command, else the current altitude.
"""

from __future__ import annotations

import numpy as np

from companion.messages import Plan, VehicleState
from companion.planner._common import cells_ahead
from companion.planner.base import PLANNERS, PlannerContext
from companion.terrain import TerrainMap


@PLANNERS.register("none", "reactive: follow the terrain right below (B.1 case 5)")
class NonePlanner:
    """Reactive: D at the vehicle's own cell (B.1 case 5)."""

    name = "none"

    def __init__(self, ctx: PlannerContext | None = None, lookback_cells: int = 10):
        self.ctx = ctx or PlannerContext()
        self.lookback_cells = lookback_cells
        self.reset()

    def reset(self) -> None:
        self._last: float | None = None

    def plan(self, t: float, state: VehicleState, terrain: TerrainMap) -> Plan:
        win = cells_ahead(terrain, state.x, 0, self.lookback_cells)
        known = np.flatnonzero(win.known)
        if known.size:
            self._last = float(win.h[known[-1]]) + self.ctx.clearance_m
        alt_ref = self._last if self._last is not None else state.alt
        return Plan(
            t=t,
            alt_ref=alt_ref,
            climb_ref=0.0,
            speed_ref=self.ctx.speed_mps,
            s=np.array([state.x]),
            alt=np.array([alt_ref]),
            planner=self.name,
        )

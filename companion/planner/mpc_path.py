"""``mpc_path``: the thesis MPC path planner (Appendix B.1 ``PathMode`` case 4) -- a reconstruction.

B.1 case 4: ``Ys = Zd(i + 25)`` (D = h + c* 2.5 m ahead), ``x0 = [alt; vz]``,
``z_ = Q.mpcPath.runMPC(x0, Ys, z_, 0.0, [Ys; 0])`` and the command is ``z_`` placed 0.1 m
(one step) ahead. ``Q.mpcPath`` is never defined in B.2 (only ``Q.mpcControl``), so the exact
model is unknown; we reconstruct it as the B.2 MPC applied to the altitude *reference*: the
double integrator ``p'' = a`` (a = planned vertical acceleration, steady input 0 as B.1's ``us``),
ZOH at ``dt = ctx.dt_s``, ``N = 50``, ``Q = diag(100, 0.01)``, ``R = 0.01``, ``P = 500 I``,
``|a_k - a_{k-1}| <= 3`` (B.2's ``dumax``, here a jerk bound of 3/dt), and -- instead of B.2's
0..100 N thrust bounds, meaningless for an acceleration -- ``-min(g, a_max) <= a <= a_max`` with
``a_max = ctx.max_vert_accel_mps2`` (a quadrotor cannot pull down harder than gravity). The
reference tracked over the whole horizon is ``[Ys, 0]``.

The plan starts from the previous plan at the new time (see ``ReferenceAnchor``; B.1 likewise
feeds its previous output ``z_`` back), or from the vehicle state on the first call / after a
drift. Output: the planned altitude and rate one control step ahead; the profile is the planned
altitudes over the horizon, placed along track at the current speed. Unknown cell at 2.5 m: the
nearest known cell behind it; none known: the plan holds its current altitude.
"""

from __future__ import annotations

import numpy as np

from companion.control.mpc import DoubleIntegratorMPC, MpcSolveError
from companion.messages import Plan, VehicleState
from companion.planner._common import ReferenceAnchor, fill_unknown, heights_ahead
from companion.planner.base import PLANNERS, PlannerContext
from companion.terrain import TerrainMap

G = 9.80665


@PLANNERS.register("mpc_path", "thesis MPC path planner, reconstructed (B.1 case 4)")
class MpcPathPlanner:
    """Reconstructed B.1 case-4 MPC path planner: tracks D 2.5 m ahead with a limited-accel MPC."""

    name = "mpc_path"

    def __init__(
        self,
        ctx: PlannerContext | None = None,
        horizon: int = 50,
        target_cells: int = 25,
        q=(100.0, 0.01),
        r: float = 0.01,
        p: float = 500.0,
        max_jerk_step: float = 3.0,
        init: str = "plan",
    ):
        self.ctx = ctx or PlannerContext()
        self.target_cells = target_cells
        a_up = self.ctx.max_vert_accel_mps2
        a_dn = min(G, a_up)
        self.dt = self.ctx.dt_s
        self.core = DoubleIntegratorMPC(self.dt, horizon, q, r, (p, p), 1.0, -a_dn, a_up, max_jerk_step)
        self.anchor = ReferenceAnchor(init)
        self.reset()

    def reset(self) -> None:
        self.anchor.reset()
        self._ys: float | None = None

    def plan(self, t: float, state: VehicleState, terrain: TerrainMap) -> Plan:
        p0, v0, a_prev, _ = self.anchor.start(t, state.alt, state.vz_up)
        h = heights_ahead(terrain, state.x, self.target_cells)
        h = fill_unknown(h, h == h)  # nan (unknown) != nan
        if h is not None:
            self._ys = float(h[-1]) + self.ctx.clearance_m
        ys = self._ys if self._ys is not None else p0
        x0 = np.array([p0, v0])
        try:
            acc = self.core.solve(x0, np.array([ys, 0.0]), a_prev)
            acc[0] = self.core.clip_first(float(acc[0]), a_prev)
        except MpcSolveError:
            acc = np.zeros(self.core.n)
        xs = self.core.predict(x0, acc)
        self.anchor.commit(t, p0, v0, acc, self.dt)
        s = state.x + max(state.vx, 0.0) * self.dt * np.arange(0, self.core.n + 1)
        alt = np.concatenate([[p0], xs[:, 0]])
        return Plan(
            t=t,
            alt_ref=float(xs[0, 0]),
            climb_ref=float(xs[0, 1]),
            speed_ref=self.ctx.speed_mps,
            s=s,
            alt=alt,
            planner=self.name,
        )

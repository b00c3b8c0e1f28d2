"""``qp``: look-ahead trajectory optimisation over the seen horizon (ours, docs/design.md §4), on OSQP.

Knots ``k = 0..N`` every ``dt_knot`` s, placed along track at the current speed
(``s_k = x + vx k dt_knot``). Decision variables: altitude ``p_1..p_N`` (relative to ``p_0`` for
conditioning), rate ``v_1..v_N`` and piecewise-constant acceleration ``a_0..a_{N-1}``. Exact double-integrator
dynamics between knots.

    minimise  sum_k w_k (p_k - D_k)^2 + w_v v_k^2 + w_a a_k^2 + (w_j / dt) (a_k - a_{k-1})^2
    subject to  -max_descent <= v_k <= max_climb          (ctx.max_descent_mps / max_climb_mps)
                -a_down <= a_k <= a_up                   (a_up = ctx.max_vert_accel_mps2,
                                                          a_down = min(that, down_accel_frac g):
                                                          no negative thrust -> at most g down)
                p_k >= upper_k + ctx.min_clearance_m            (hard)

``D_k = mean h over the knot's cells + c*``, ``upper_k`` the highest sample seen over them (the
map's ``upper``), so a narrow spike between knot centres still sets the floor. A floor that
cannot be reached within the rate/acceleration limits (an obstacle seen too late) is lowered to
the highest reachable altitude -- the climb-as-hard-as-allowed profile -- so the problem is
always feasible and the plan then climbs at the limit.

Unknown knots (no known cell): no tracking term (weight ``1e-6 w``, which keeps the Hessian's
sparsity fixed), the floor is the highest known ``upper`` of the nearest known knots before and
after + min clearance, and the rate must be >= 0 there and at the known knot just before -- the
plan never descends into unknown terrain. If even the first knots are unknown, the floor is the
highest sample up to 2 m behind.
A beam that does not see ahead (a downward one: :mod:`companion.terrain.lookahead`) leaves every knot
ahead unknown, and that rule would forbid any descent: then the unknown knots take the newest seen ground
as theirs -- tracked at its height + c*, the floor over the highest ground seen recently + min clearance,
descending within the rate limits (``last_seen`` holds the assumption, None while the beam sees ahead).
Rate bounds are relaxed to what is reachable from the initial rate under the acceleration
limits, so the problem is always feasible.

The plan starts from the previous plan at the new time (``ReferenceAnchor``), or from the
vehicle's ``(alt, vz_up)`` on the first call and after a drift (``init="state"`` always uses the
vehicle). The OSQP problem is built once; each cycle updates ``q``, ``l``, ``u`` (and the
tracking weights on P's diagonal only when the known/unknown pattern changes) and warm-starts.
Output: ``alt_ref``/``climb_ref`` = the plan ``lead_s`` (default one control step) ahead; the
profile ``s``, ``alt`` = the knots.

It is solved every ``replan_s`` (default 0.05 s: 20 Hz, 0.5 m of flight at 10 m/s, against a horizon
of 6 s; 0 = every cycle). In between, the last plan is flown on -- its own trajectory ``lead_s``
ahead and its profile -- unless the vehicle has drifted from it, which solves at once. The solve is
most of the companion's compute, so this cuts the cycle's mean cost about fivefold.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from companion.control._osqp import OsqpCycle
from companion.messages import Plan, VehicleState
from companion.planner._common import ReferenceAnchor
from companion.planner.base import PLANNERS, PlannerContext
from companion.terrain import GroundSeen, TerrainMap, ground_seen_ctx

log = logging.getLogger(__name__)

G = 9.8


@PLANNERS.register("qp", "look-ahead trajectory QP over the seen horizon (OSQP), hard min clearance")
class QpPlanner:
    """Look-ahead QP (OSQP) with rate/acceleration limits and a hard minimum clearance."""

    name = "qp"

    def __init__(
        self,
        ctx: PlannerContext | None = None,
        knots: int = 40,
        dt_knot: float = 0.15,
        w_track: float = 1.0,
        w_rate: float = 0.01,
        w_acc: float = 0.05,
        w_jerk: float = 0.02,
        down_accel_frac: float = 0.8,
        lead_s: float | None = None,
        init: str = "plan",
        eps: float = 1e-4,
        behind_m: float = 2.0,
        polish: bool = True,
        replan_s: float = 0.05,
    ):
        self.ctx = c = ctx or PlannerContext()
        if knots < 2 or dt_knot <= 0:
            raise ValueError(f"qp: need knots >= 2 and dt_knot > 0, got {knots}, {dt_knot}")
        if not replan_s >= 0:
            raise ValueError(f"qp: need replan_s >= 0, got {replan_s}")
        self.replan_s = replan_s
        self.n, self.dt = knots, dt_knot
        self.w_track = w_track
        self.a_up = c.max_vert_accel_mps2
        self.a_dn = min(c.max_vert_accel_mps2, down_accel_frac * G)
        self.lead_s = c.dt_s if lead_s is None else lead_s
        self.behind_m = behind_m
        self.anchor = ReferenceAnchor(init)
        self._build(w_rate, w_acc, w_jerk, eps, polish)
        self.reset()

    # --- problem structure (fixed) --------------------------------------------------------------
    def _build(self, w_rate, w_acc, w_jerk, eps, polish) -> None:
        import osqp  # here, not at import: a flight without an OSQP stage starts ~0.3 s sooner
        from scipy import sparse

        n, dt = self.n, self.dt
        self._ia = 2 * n
        nv = 3 * n
        eye, shift = sparse.eye(n, format="csc"), sparse.eye(n, k=-1, format="csc")
        dj = eye - shift  # a_k - a_{k-1}; a_{-1} enters q
        p_a = 2.0 * (w_acc * eye + (w_jerk / dt) * (dj.T @ dj))
        p = sparse.block_diag([2.0 * self.w_track * eye, 2.0 * w_rate * eye, p_a], format="csc")
        self._p = sparse.triu(p, format="csc")
        self._p_y_idx = self._p.indptr[:n].copy()  # one entry per y column: its diagonal
        self._w_jerk = w_jerk
        # dynamics: y_{k+1} - y_k - dt v_k - dt^2/2 a_k = 0 ; v_{k+1} - v_k - dt a_k = 0
        # (y_0 = 0 and v_0 are data: they appear in the first rows' bounds)
        z = sparse.csc_matrix((n, n))
        dyn_y = sparse.hstack([eye - shift, -dt * shift, -0.5 * dt * dt * eye])
        dyn_v = sparse.hstack([z, eye - shift, -dt * eye])
        rows_v = sparse.hstack([z, eye, z])
        rows_a = sparse.hstack([z, z, eye])
        rows_f = sparse.hstack([eye, z, z])
        self._a = sparse.vstack([dyn_y, dyn_v, rows_v, rows_a, rows_f], format="csc")
        self._q = np.zeros(nv)
        self._l = np.zeros(5 * n)
        self._u = np.zeros(5 * n)
        self._l[3 * n : 4 * n], self._u[3 * n : 4 * n] = -self.a_dn, self.a_up
        self._u[4 * n :] = np.inf
        self._solver = osqp.OSQP()
        self._solver.setup(
            self._p,
            self._q,
            self._a,
            self._l,
            self._u,
            verbose=False,
            warm_starting=True,
            eps_abs=eps,
            eps_rel=eps,
            max_iter=4000,
            polishing=polish,
            polish_refine_iter=3,
        )
        self._fast = OsqpCycle(self._solver)
        self._mask: bytes | None = None  # known_k of the last cycle, as bytes
        self._tk = dt * np.arange(1, n + 1)
        self._tk0 = np.concatenate([[0.0], self._tk])
        self._mid = np.arange(n) + 0.5

    def reset(self) -> None:
        self.anchor.reset()
        self.last_status = ""
        self.last_iter = 0
        self.solves = 0
        self._last: tuple[float, Plan] | None = None  # (t, plan) of the last solve
        self.last_seen: GroundSeen | None = None  # the newest seen ground taken as the ground ahead, or None

    # --- terrain at the knots -------------------------------------------------------------------
    def knot_terrain(self, x: float, speed: float, terrain: TerrainMap):
        """(D_k, floor_k, known_k) for knots 1..N: desired altitude, min altitude, any cell known."""
        c = self.ctx
        ds = speed * self.dt
        cell = terrain.cell_m
        behind = int(round(self.behind_m / cell))
        i0 = terrain.cell_of(x)
        lo_i, hi_i = i0 - behind, i0 + math.ceil((self.n + 0.5) * ds / cell) + 1
        raw = terrain.raw_cells(lo_i, hi_i)
        if raw is not None:  # all inside the map (the usual case): reduce the map's own arrays
            mean, up, count = raw  # up is -inf where unknown
            known = count > 0
            s = np.arange(lo_i, hi_i + 1, dtype=np.int64) * cell  # = TerrainMap.window's cell centres
        else:
            win = terrain.window_cells(lo_i, hi_i)
            s, known, mean = win.s, win.known, win.h
            up = np.where(known, win.upper, -np.inf)
        edges = x + ds * self._mid
        edges[0] = x  # knot 1 also covers the cells between the vehicle and its own span
        starts = np.minimum(np.searchsorted(s, edges - 1e-9), s.size - 1)
        up_k = np.maximum.reduceat(up, starts)
        cnt_k = np.add.reduceat(known, starts, dtype=float)
        h_k = np.add.reduceat(np.where(known, mean, 0.0), starts)
        known_k = cnt_k > 0
        nk = int(np.count_nonzero(known_k))
        if nk == self.n:  # all known: what the general expressions below give, in fewer steps
            self.last_seen = None
            return h_k / cnt_k + c.clearance_m, up_k + c.min_clearance_m, known_k
        seen = self.last_seen = ground_seen_ctx(terrain, x, speed, c)
        if seen is not None:  # no look-ahead: the newest seen ground stands for the unknown knots
            d_k = np.where(known_k, h_k / np.maximum(cnt_k, 1.0), seen.h) + c.clearance_m
            floor_up = np.maximum(np.where(known_k, up_k, -np.inf), seen.highest)
            return d_k, floor_up + c.min_clearance_m, np.ones(self.n, dtype=bool)
        d_k = np.where(known_k, h_k / np.maximum(cnt_k, 1.0), np.nan) + c.clearance_m
        # unknown knots: the highest upper of the nearest known knots before and after
        if nk and known_k[:nk].all():  # known knots, then unknown ones beyond the beam's reach: usual
            floor_up = up_k.copy()  # (no known knot after an unknown one: the one before rules)
            floor_up[nk:] = up_k[nk - 1]
            return d_k, floor_up + c.min_clearance_m, known_k
        behind_up = up[: behind + 1].max(initial=-np.inf)
        idx = np.arange(self.n)
        prev_i = np.maximum.accumulate(np.where(known_k, idx, -1))
        nxt = np.where(known_k, idx, self.n)
        next_i = np.minimum.accumulate(nxt[::-1])[::-1]
        prev_up = np.where(prev_i >= 0, up_k[np.maximum(prev_i, 0)], behind_up)
        next_up = np.where(next_i < self.n, up_k[np.minimum(next_i, self.n - 1)], -np.inf)
        floor_up = np.where(known_k, up_k, np.maximum(prev_up, next_up))
        return d_k, floor_up + c.min_clearance_m, known_k

    # --- one cycle --------------------------------------------------------------------------------
    def plan(self, t: float, state: VehicleState, terrain: TerrainMap) -> Plan:
        c, n = self.ctx, self.n
        p0, v0, a_prev, anchored = self.anchor.start(t, state.alt, state.vz_up)
        last = self._last
        if last is not None and not anchored and t - last[0] < self.replan_s - 1e-9:
            return self._continue(t, last[1])
        speed = max(state.vx, 0.0)
        d_k, floor_k, known_k = self.knot_terrain(state.x, speed, terrain)
        mask = known_k.tobytes()
        if mask != self._mask:
            w = np.where(known_k, self.w_track, 1e-6 * self.w_track)
            self._solver.update(Px=2.0 * w, Px_idx=self._p_y_idx)
            self._mask = mask
            self._wk = w
            self._all_known = bool(known_k.all())
            # rate bounds: no descent over unknown knots -- v_k >= 0 on unknown knots and on the
            # known knot before one: the rate is linear between knots, so the altitude cannot
            # decrease from the last known knot into the unknown
            no_descent = ~known_k
            no_descent[:-1] |= ~known_k[1:]
            self._v_lo = np.where(no_descent, 0.0, -c.max_descent_mps)
        q, lo, hi = self._q, self._l, self._u
        q[:n] = -2.0 * self._wk * (d_k - p0 if self._all_known else np.where(known_k, d_k - p0, 0.0))
        q[self._ia] = -2.0 * (self._w_jerk / self.dt) * a_prev
        # first dynamics rows carry the initial state
        lo[0] = hi[0] = v0 * self.dt
        lo[n] = hi[n] = v0
        # rate bounds, relaxed to what is reachable from v0
        v_lo = self._v_lo
        lo[2 * n : 3 * n] = np.minimum(v_lo, v0 + self.a_up * self._tk)
        hi[2 * n : 3 * n] = np.maximum(c.max_climb_mps, v0 - self.a_dn * self._tk)
        lo[4 * n : 5 * n] = np.minimum(floor_k - p0, self._reachable(v0) - 1e-6)
        self._fast.update(q=q, l=lo, u=hi)
        res = self._fast.solve()
        self.solves += 1
        self.last_status, self.last_iter = res.status, res.iter
        if res.x is None or not np.isfinite(res.x).all():
            log.warning("qp: OSQP failed (%s); climbing at the limit", res.status)
            acc = np.full(n, self.a_up)
            y = self._rollout(v0, acc)
        else:
            y, acc = res.x[:n], res.x[2 * n : 3 * n]
        self.anchor.commit(t, p0, v0, acc, self.dt)
        lead = self.lead_s
        a0 = float(acc[0])
        alt_ref = p0 + v0 * lead + 0.5 * a0 * lead * lead
        climb_ref = v0 + a0 * lead
        s = state.x + speed * self._tk0
        alt = np.empty(n + 1)
        alt[0] = p0 + 0.0
        alt[1:] = p0 + y
        plan = Plan(
            t=t,
            alt_ref=float(alt_ref),
            climb_ref=float(climb_ref),
            speed_ref=c.speed_mps,
            s=s,
            alt=alt,
            planner=self.name,
        )
        self._last = (t, plan)
        return plan

    def _continue(self, t: float, last: Plan) -> Plan:
        """Between solves: the last plan flown on -- its trajectory ``lead_s`` ahead, its profile (in
        along-track distance, still valid as the vehicle moves along it)."""
        alt_ref, climb_ref, _ = self.anchor.at(t + self.lead_s)
        return Plan(
            t=t,
            alt_ref=alt_ref,
            climb_ref=climb_ref,
            speed_ref=last.speed_ref,
            s=last.s,
            alt=last.alt,
            planner=self.name,
        )

    def _reachable(self, v0: float) -> np.ndarray:
        """Highest altitude (relative to p0) reachable at each knot: climb as hard as allowed."""
        vc, t = self.ctx.max_climb_mps, self._tk
        acc = self.a_up if v0 <= vc else -self.a_dn
        t_star = (vc - v0) / acc
        tt = np.minimum(t, t_star)
        return v0 * tt + 0.5 * acc * tt * tt + vc * (t - tt)

    def _rollout(self, v0: float, acc: np.ndarray) -> np.ndarray:
        v = v0 + np.cumsum(acc) * self.dt
        v_prev = np.concatenate([[v0], v[:-1]])
        y = np.cumsum(v_prev * self.dt + 0.5 * acc * self.dt * self.dt)
        return y

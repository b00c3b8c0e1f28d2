"""``envelope``: altitude AND along-track speed over the seen horizon (ours; ``qp`` plans altitude only).

Every ``replan_s`` it plans, from the terrain map:

1. **The ground's ceiling per cell** ``G``: the highest sample where the cell was hit, else the
   free-space bound (the lowest beam that crossed it: the ground there is lower; a no-return's
   beam bounds every cell under it), else unknown. The first unknown cell ahead is **the wall**:
   nothing is known beyond it, so it counts as a wall of any height at the beam's reach.
   The floor is ``F = G + min_clearance`` (widened by ``pos_margin_m`` along track).
2. **The speed** ``v_t`` (``<= ctx.speed_mps``): the highest for which, with the planner's horizontal
   deceleration ``a = brake_frac g tan(max_tilt)`` (the tilt, not the comfort limit: this is the braking that
   keeps the guarantee) and a reaction time ``reaction_s``
   (the vehicle keeps its speed -- and its acceleration, read from its pitch -- that long before it brakes),

   * the vehicle can still stop ``stop_margin_m`` short of the wall: ``v t_r + v^2 / 2a <= d_wall -
     stop_margin`` (a vehicle already too fast brakes at once: ``v_t = 0``);
   * it reaches no cell ahead before it can have climbed to that cell's floor: the arrival time
     (keep the speed ``t_r``, brake to ``v_t``, hold it) ``T_j >= tau_j``, the time the altitude
     needs to reach ``F_j + alt_margin_m`` climbing as hard as allowed from the plan's state
     (``ctx.max_climb_mps``, ``ctx.max_vert_accel_mps2``). Closed form per cell, the minimum over
     the cells; ``v_t = 0`` (stop) when no speed satisfies it.

   It speeds back up at ``accel_frac g tan(max_tilt)``, at most the airframe's ``max_accel_mps2`` (the
   comfort limit: every preset's is below ``0.8 g tan(max_tilt)``, so that is what it uses).
3. **The altitude**: the ``qp`` planner's QP (same variables and rate/acceleration limits; light
   acceleration and jerk weights, ``w_acc`` 0.001 and ``w_jerk`` 0.0005 -- ``qp`` has 0.05 / 0.02 --:
   heavier ones cut the crest of a constant slope, the thesis ramp at 40 m / 10 m/s flew 1.7x the oracle's
   rms at 0.01 / 0.005 and 1.2x with these; hard floor relaxed to the reachable climb) with the knots where
   the speed plan puts the vehicle (``s_k``: from the current speed to ``v_t`` at the limits, then ``v_t``),
   so a stop stacks the knots in place. The last knot's floor (and its target: the clearance over the
   highest ground) also covers the next ``lift_m`` ahead, and stopped at the wall (``blocked``) the plan
   climbs at the limit until the beam sees over what stands there and the wall moves on. Over cells bounded
   only by free space there is no tracking term and the floor is the bound + min clearance (it may keep
   flying, never below what the known ground and the bounds allow); it never descends into unknown cells.

**Guarantee (fly within the distance it can see).** At every replan the commanded speed lets the
vehicle stop short of the first unknown cell, or it brakes at once; and it reaches a cell only after
it can have climbed above the worst ground the map allows there (the known highest sample or the
free-space bound) + min clearance. So, as long as the vehicle decelerates at ``a``, reacts within
``reaction_s`` and tracks the altitude plan within ``alt_margin_m`` (``brake_frac``/``accel_frac``
keep the planner well inside the tilt limit), it never flies into ground it has not seen, on any
terrain whose slopes the airframe can climb at zero speed (vertical faces included: it stops and
climbs). It starts with the first beam: before it the speed is kept, and the stretch between the
vehicle and its first hits is taken as no higher than those hits (nothing else can be known about it
at engagement). It holds while the beam sees ahead (:mod:`companion.terrain.lookahead`: its newest hit
lands ahead of the vehicle -- however short: a face seen close ahead is a wall -- or the map is known to
the distance needed ahead), whatever the tilt the config accepts (the closed-loop test below). A beam
that does not (a downward one: it lands under or behind the vehicle, and the wall stands at the vehicle
itself, where the plan would stop and climb for ever) sees no ground ahead, and nothing can be guaranteed
about what is there: the unknown cells ahead take the newest seen ground as theirs (its height the
target, the highest ground seen recently + min clearance the floor, the descent within its limits) and
the speed is the one for that ground, as ArduCopter's surface tracking follows a downward rangefinder
(``last_seen`` holds the assumption; the pipeline says it in the log).

Three options, off by default (``docs/tracking.md`` measures them; none is a safe default yet):
``split_band`` plans the climb within the bounded-authority band's up side and the descent within its
down side (``ctx.band_up_mps2`` / ``band_down_mps2``, each / the controller's margin) instead of both
within the smaller side -- the thesis airframe at 10 m may climb at 4.25 m/s^2, not 0.74 --: it climbs
(and so flies) faster, then cannot come down as fast, and flies high over steps and sines at low
clearance. ``descend_unknown`` drops the rule that the plan may not descend at the known knot before an
unknown one or over it (the wall already bounds the speed, and the floor over unknown knots stays the
highest one known before them). ``w_time`` (m^2/s) is the speed trade: it also solves the altitude plan at
``trade_frac`` of the guarantee's speed and flies that when its squared tracking error + ``w_time`` x its
time, up to the distance the slower plan covers, is the lower (``last_limit`` "track"). It is only ever
slower than the guarantee allows, at the cost of a second QP solve per replan.

Output: ``alt_ref``/``climb_ref`` the altitude plan ``lead_s`` ahead, ``speed_ref`` the speed plan
(rate-limited up by the acceleration limit, a braking target at once). The profile ``s``/``alt``
is the altitude plan at the knots' times with ``s = x + vx t_k`` (the current speed): a controller
that maps the profile to time with the current speed (``mpc``) reads the planned altitude at the
right time even while the speed changes; ``s`` collapses to ``x`` when the vehicle stands still.
``last_positions`` holds the planned along-track positions of the knots, ``last_limit`` what set
the speed ("cruise", "wall", "climb").
"""

from __future__ import annotations

import logging
import math

import numpy as np

from companion.messages import Plan, VehicleState
from companion.planner.base import PLANNERS, PlannerContext
from companion.planner.qp import QpPlanner
from companion.terrain import TerrainMap, ground_seen_ctx

log = logging.getLogger(__name__)

G = 9.8
BLOCKED_MPS = 0.05  # m/s: a wall-limited speed below this is a stop (climb until the beam sees over)
MARGIN_EPS_M = 0.05  # m: with ``margin_floor`` the QP's floor is this over floor + alt_margin_m


@PLANNERS.register(
    "envelope", "altitude + speed over the seen horizon (OSQP): slows or stops where it cannot climb in time"
)
class EnvelopePlanner(QpPlanner):
    """Altitude and along-track speed, within the airframe's limits and the distance the beam has seen."""

    name = "envelope"

    def __init__(
        self,
        ctx: PlannerContext | None = None,
        knots: int = 40,
        dt_knot: float = 0.15,
        w_track: float = 1.0,
        w_rate: float = 0.001,
        w_acc: float = 0.001,
        w_jerk: float = 0.0005,
        down_accel_frac: float = 0.8,
        brake_frac: float = 0.8,
        accel_frac: float = 0.8,
        reaction_s: float = 0.5,
        stop_margin_m: float = 2.0,
        pos_margin_m: float = 1.0,
        alt_margin_m: float = 0.5,
        climb_lag_s: float = 0.2,
        lift_m: float = 4.0,
        slack_s: float = 0.5,
        ramp_lead_s: float = 0.3,
        lead_s: float | None = None,
        init: str = "plan",
        eps: float = 1e-4,
        behind_m: float = 2.0,
        polish: bool = True,
        replan_s: float = 0.05,
        split_band: bool = False,
        descend_unknown: bool = False,
        w_time: float | None = None,
        trade_frac: float = 0.7,
    ):
        super().__init__(
            ctx, knots, dt_knot, w_track, w_rate, w_acc, w_jerk, down_accel_frac, lead_s, init, eps,
            behind_m, polish, replan_s,
        )  # fmt: skip
        c = self.ctx
        for name, v in (("brake_frac", brake_frac), ("accel_frac", accel_frac)):
            if not 0.0 < v <= 1.0:
                raise ValueError(f"envelope: {name} must be in (0, 1], got {v}")
        for name, v in (
            ("reaction_s", reaction_s), ("stop_margin_m", stop_margin_m), ("pos_margin_m", pos_margin_m),
            ("alt_margin_m", alt_margin_m), ("climb_lag_s", climb_lag_s), ("lift_m", lift_m),
        ):  # fmt: skip
            if not v >= 0.0:
                raise ValueError(f"envelope: {name} must be >= 0, got {v}")
        tilt = getattr(c, "max_tilt_rad", 0.2)
        if not 0.0 < tilt < math.pi / 2:
            raise ValueError(f"envelope: the tilt limit must be in (0, 90) deg, got {math.degrees(tilt):.1f}")
        # braking to keep the guarantee may use the tilt (with the brake_frac margin); speeding up keeps
        # to the airframe's comfort limit too
        self.split_band = split_band
        self.descend_unknown = descend_unknown
        if w_time is not None and not w_time > 0.0:
            raise ValueError(f"envelope: w_time must be > 0 (or unset), got {w_time}")
        if not 0.0 < trade_frac < 1.0:
            raise ValueError(f"envelope: trade_frac must be in (0, 1), got {trade_frac}")
        self.w_time, self.trade_frac = w_time, trade_frac
        if split_band and c.band_up_mps2 is not None and c.band_down_mps2 is not None:
            # each direction within its own side of the bounded-authority band (the qp planner plans both
            # within the smaller side): the thesis airframe at 40 m may climb at 3.72 m/s^2, not 1.77
            self.a_up = c.band_up_mps2
            self.a_dn = min(c.band_down_mps2, down_accel_frac * G)
            n = self.n
            self._l[3 * n : 4 * n], self._u[3 * n : 4 * n] = -self.a_dn, self.a_up
        self.a_brk = brake_frac * G * math.tan(tilt)
        self.a_acc = min(accel_frac * G * math.tan(tilt), getattr(c, "max_accel_mps2", math.inf))
        self.t_r = reaction_s
        self.stop_margin = stop_margin_m
        self.pos_margin = pos_margin_m
        self.alt_margin = alt_margin_m
        self.climb_lag = climb_lag_s
        self.lift_m = lift_m
        self.slack_s = slack_s
        self.ramp_lead_s = ramp_lead_s
        self._tk_all = np.concatenate([[0.0], self._tk])
        # a route's legs (set by the pipeline, Pipeline.set_track): the altitude plan keeps the alt_margin_m
        # above the floor that the speed bound asks of it (see ``plan``); off on a single line
        self.margin_floor = False
        from scipy.ndimage import maximum_filter1d  # here, not at import (as osqp in qp)

        self._max_filter = maximum_filter1d

    def sight_note(self) -> str | None:
        """What the beam's reach allows at the mission's clearance over level ground, when that is below the
        asked speed (None otherwise): the speed that still stops ``stop_margin_m`` short of the first unseen
        ground, the beam seeing ``clearance tan(tilt)`` ahead (less when pitched nose-down)."""
        c = self.ctx
        if not 0.0 < c.tilt_rad < math.pi / 2:
            return None  # a downward beam sees nothing ahead: the look-ahead decision says so
        sight = c.clearance_m * math.tan(c.tilt_rad)
        v = self.speed_target(0.0, np.zeros(0), np.zeros(0), sight)[0]
        if v >= c.speed_mps:
            return None
        return (
            f"at {c.clearance_m:g} m the {math.degrees(c.tilt_rad):.0f} deg beam sees {sight:.1f} m ahead "
            f"over level ground: stopping short of what it has not seen allows {v:.1f} m/s of the asked "
            f"{c.speed_mps:g} (braking at {self.a_brk:.2f} m/s^2 from the tilt limit): about what it flies"
        )

    def reset(self) -> None:
        super().reset()
        self._speed_ref: float | None = None
        self._t_ref = 0.0
        self._knots_t = np.zeros(0)  # absolute time of knots 0..N of the last solve
        self._knots_alt = np.zeros(0)
        self.last_positions = np.zeros(0)
        self.last_limit = ""
        self.last_wall_m = math.inf
        self.blocked = False
        self._v_t = self.ctx.speed_mps
        self._umask: bytes | None = None
        self._start: tuple[float, float, float] | None = None  # (s from, s to, highest ground) at engagement

    # --- the map ahead ------------------------------------------------------------------------
    def _cells(self, x: float, v0: float, terrain: TerrainMap):
        """(s, mean, known, ceiling G, behind, lowest) from ``behind_m`` behind to the look-ahead length;
        ``lowest``: no look-ahead, the highest ground seen recently (no floor below it + min clearance)."""
        c = self.ctx
        v = c.speed_mps
        length = (
            v * self.n * self.dt + v * self.t_r + v * v / (2 * self.a_brk) + self.stop_margin
            + self.lift_m + self.pos_margin + 2.0
        )  # fmt: skip
        length = min(length, terrain.ahead_m - 1.0)
        cell = terrain.cell_m
        i0 = terrain.cell_of(x)
        behind = int(round(self.behind_m / cell))
        win = terrain.window_cells(i0 - behind, i0 + int(math.ceil(length / cell)))
        known = win.known
        free = win.free if win.free is not None else np.full(known.size, np.inf)
        ceil_g = np.where(known, win.upper, free)  # inf: unknown
        if self._start is None:  # the ground under the start: no higher than the first hits ahead
            first = np.flatnonzero(known[behind:])
            if first.size:
                j = behind + int(first[0])
                top = float(
                    win.upper[j : j + int(round(2.0 / cell)) + 1][
                        known[j : j + int(round(2.0 / cell)) + 1]
                    ].max()
                )
                self._start = (x - self.behind_m - 1.0, float(win.s[j]), top)
        if self._start is not None:
            lo, hi, top = self._start
            sel = (win.s >= lo) & (win.s < hi) & ~known
            if sel.any():
                ceil_g = np.where(sel, np.minimum(ceil_g, top), ceil_g)
        seen = self.last_seen = ground_seen_ctx(terrain, x, v0, c)
        mean, lowest = win.h, None
        if seen is not None:  # no look-ahead: the unknown cells take the newest seen ground as theirs
            if self._start is None:  # the beam has seen the ground (under or behind): nothing to assume
                self._start = (x, x, seen.h)
            # every cell not hit: a free-space bound there only caps the assumption (the ground is at most
            # the bound); taken as the ground itself, the bound a near-vertical beam leaves just ahead when
            # pitched nose up (a metre under the vehicle) stopped a flight over flat ground every ~2 s
            assumed = ~known
            ceil_g = np.where(assumed, np.minimum(free, seen.h), ceil_g)
            mean = np.where(assumed, seen.h, mean)
            known = known | assumed
            lowest = seen.highest  # the floor stays over the highest ground seen recently
        return win.s, mean, known, ceil_g, behind, lowest

    # --- speed --------------------------------------------------------------------------------
    def _tau(self, dz: np.ndarray, v0: float) -> np.ndarray:
        """Shortest time to climb ``dz`` (m, relative to the plan's altitude) from rate ``v0``."""
        vc, a = self.ctx.max_climb_mps, self.a_up
        v0 = min(v0, vc)
        t_star = (vc - v0) / a
        y_star = v0 * t_star + 0.5 * a * t_star * t_star
        dzp = np.maximum(dz, 0.0)
        t_acc = (-v0 + np.sqrt(np.maximum(v0 * v0 + 2 * a * dzp, 0.0))) / a
        t = np.where(dzp <= y_star, t_acc, t_star + (dzp - y_star) / vc)
        return np.where(dz > 0, t + self.climb_lag, 0.0)

    def speed_target(
        self, v0: float, d: np.ndarray, tau: np.ndarray, d_wall: float, a_now: float = 0.0
    ) -> tuple[float, str]:
        """Highest speed ``v_t`` for the wall at ``d_wall`` and cells at ``d`` (> 0) needing ``tau`` (s),
        from speed ``v0``; a vehicle speeding up at ``a_now`` keeps doing so for the reaction time."""
        a, tr, vmax = self.a_brk, self.t_r, self.ctx.speed_mps
        room = d_wall - self.stop_margin
        limit = "cruise"
        a_r = max(a_now, 0.0)
        d1 = v0 * tr + 0.5 * a_r * tr * tr  # covered before the brakes bite ...
        v_r = v0 + a_r * tr  # ... and the speed they start from
        if d1 + v_r * v_r / (2 * a) > room:
            # too fast to keep the speed through the reaction time: brake now -- at ``a`` when that still
            # stops in time (the target the speed at the next replan, braking at ``a``: the target stays
            # continuous, a speed at the limit is not sent to 0 and back), else to a stop at once (the
            # speed loop brakes at the tilt limit)
            v_wall = max(v0 - a * self.replan_s, 0.0) if v0 * v0 / (2 * a) <= room else 0.0
        else:
            v_wall = -a * tr + math.sqrt(a * a * tr * tr + 2 * a * max(room, 0.0))
            if v_wall > v0 and a_r > 0.0:  # speeding up: only as far as it can stop still accelerating
                # (u = the speed after the reaction time at a_r: u tr - a_r tr^2 / 2 + u^2 / 2a = room);
                # faster, its own acceleration would carry it past the stopping distance within the
                # reaction time and the next replan would brake (a speed chattering at the limit)
                u = -a * tr + math.sqrt(a * a * tr * tr + 2 * a * max(room + 0.5 * a_r * tr * tr, 0.0))
                v_wall = min(v_wall, max(u - a_r * tr, v0))
        v_t = vmax
        if v_wall < v_t:
            v_t, limit = v_wall, "wall"
        sel = tau > 0
        if sel.any():
            d, tau = d[sel], tau[sel]
            v_avg = d / tau
            dp = d - d1
            tp = tau - tr
            b = v_r - a * tp
            root = b + np.sqrt(np.maximum(b * b + 2 * a * dp - v_r * v_r, 0.0))
            root = np.clip(root, 0.0, v0)
            can_stop = v_r * v_r < 2 * a * dp
            t_b = tr + (v_r - np.sqrt(np.maximum(v_r * v_r - 2 * a * dp, 0.0))) / a
            feasible = (dp > 0) & (can_stop | (t_b >= tau))
            v_brk = np.where(feasible, root, 0.0)
            v_j = np.where(v_avg >= v0, v_avg, v_brk)
            # a cell the vehicle reaches before tau whatever it does now: braking does not help a
            # shortfall of a fraction of a second (the altitude plan climbs at the limit for it)
            v_j = np.where((v_avg < v0) & ~feasible & (tau <= self.slack_s), np.inf, v_j)
            v_climb = float(v_j.min())
            if v_climb < v_t:
                v_t, limit = v_climb, "climb"
        return max(v_t, 0.0), limit

    def _positions(self, v0: float, v_t: float) -> np.ndarray:
        """Along-track distance from now at the knots' times 0..N: ramp from v0 to v_t, then v_t."""
        a = self.a_acc if v_t >= v0 else self.a_brk
        t = self._tk_all
        t_ramp = abs(v_t - v0) / a
        acc = a if v_t >= v0 else -a
        tt = np.minimum(t, t_ramp)
        return v0 * tt + 0.5 * acc * tt * tt + v_t * (t - tt)

    # --- one cycle ----------------------------------------------------------------------------
    def plan(self, t: float, state: VehicleState, terrain: TerrainMap) -> Plan:
        c = self.ctx
        p0, v0z, a_prev, anchored = self.anchor.start(t, state.alt, state.vz_up)
        last = self._last
        if (
            last is not None
            and not anchored
            and self._start is not None
            and t - last[0] < self.replan_s - 1e-9
        ):
            return self._continue(t, state)
        x, v0 = state.x, max(state.vx, 0.0)
        s, mean, known, ceil_g, behind, lowest = self._cells(x, v0, terrain)
        cell = terrain.cell_m
        # the wall: the first unknown cell from the vehicle on
        ahead_unknown = np.flatnonzero(~np.isfinite(ceil_g[behind:]))
        wall_i = behind + int(ahead_unknown[0]) if ahead_unknown.size else s.size
        d_wall = (s[wall_i] - 0.5 * cell - x) if wall_i < s.size else (s[-1] - x)
        self.last_wall_m = d_wall
        floor = ceil_g + c.min_clearance_m
        if lowest is not None:
            floor = np.maximum(floor, lowest + c.min_clearance_m)
        if self._start is None and terrain.hits == 0:
            # nothing seen yet (every reading a no-return): a no-return's free air bounds the ground under
            # the vehicle's own cell at the vehicle's own height -- taken as ground, its floor (bound + min
            # clearance) lifted a hover at 40 m over a 30 % downslope to 56.6 m (10 m floor + 6.6 m of
            # overshoot with no ground to track). No ground was seen: hold the altitude, never climb for it
            floor = np.minimum(floor, p0)
        finite = np.isfinite(floor)
        # unknown cells: at the highest floor known before them (the QP never plans into them)
        if not finite.all():
            fill = np.where(finite, floor, -np.inf)
            fill = np.maximum.accumulate(fill)
            first = floor[finite][0] if finite.any() else state.alt
            floor = np.where(finite, floor, np.where(np.isfinite(fill), fill, first))
        # along-track position uncertainty: a cell's floor holds pos_margin_m either side
        w = int(round(self.pos_margin / cell))
        if w > 0:
            floor = self._max_filter(floor, size=2 * w + 1, mode="nearest")
        # speed: wall and time-to-climb over the cells between the vehicle and the wall
        sel = slice(behind + 1, wall_i)
        d = s[sel] - x
        tau = self._tau(floor[sel] + self.alt_margin - p0, v0z)
        v_t, limit = self.speed_target(v0, d, tau, d_wall, -G * math.tan(state.pitch))
        if self._start is None:  # no beam yet (the first cycles after engaging): keep the speed
            v_t, limit = min(v0, c.speed_mps), "no beam yet"
        self.last_limit = limit
        args = (limit, x, p0, v0z, a_prev, v0, s, mean, known, floor, ceil_g, wall_i, d_wall)
        if self.margin_floor:
            # the speed bound lets the vehicle reach a cell only at ``floor + alt_margin``; the QP's floor is
            # raised to that (and MARGIN_EPS_M over it, so the plan's own altitude needs no climb), or a plan
            # resting just above the floor keeps "climb" binding at the next cell for ever: after a route's
            # corner the 45 deg beam's free-space wedge held it at 0.1-0.2 m/s for 20 s (docs/missions.md)
            qp_floor = floor + (self.alt_margin + MARGIN_EPS_M)
            args = (limit, x, p0, v0z, a_prev, v0, s, mean, known, qp_floor, ceil_g, wall_i, d_wall)
        y, acc, sk, d_k, known_k, self.blocked = self._alt_for(v_t, *args)
        if self.w_time is not None and v_t > 1.0 and not self.blocked:
            # the speed trade (off by default): a slower speed where the altitude plan at v_t misses the
            # target by more than the time it costs (the oracle's objective, w_time m^2 per s), per metre
            v2 = self.trade_frac * v_t
            y2, acc2, sk2, d2, k2, _ = self._alt_for(v2, *args)
            reach = sk2[-1]  # both compared over the distance the slower one covers in the horizon
            if self._trade_cost(p0, y2, d2, k2, sk2, reach) < self._trade_cost(
                p0, y, d_k, known_k, sk, reach
            ):
                v_t, limit, y, acc, sk = v2, "track", y2, acc2, sk2
                self.last_limit = limit
        self.last_positions = sk
        self.anchor.commit(t, p0, v0z, acc, self.dt)
        lead = self.lead_s
        a0 = float(acc[0])
        alt_ref = p0 + v0z * lead + 0.5 * a0 * lead * lead
        climb_ref = v0z + a0 * lead
        self._knots_t = t + self._tk_all
        self._knots_alt = np.concatenate([[p0], p0 + y])
        speed_ref = self._speed(t, v0, v_t)
        plan = Plan(
            t=t,
            alt_ref=float(alt_ref),
            climb_ref=float(climb_ref),
            speed_ref=speed_ref,
            s=self._profile_s(t, state),
            alt=self._knots_alt,
            planner=self.name,
        )
        self._last = (t, plan)
        self._v_t = v_t
        return plan

    def _alt_for(self, v_t, limit, x, p0, v0z, a_prev, v0, s, mean, known, floor, ceil_g, wall_i, d_wall):
        """The altitude plan with the knots where the speed plan to ``v_t`` puts them:
        (y, acc, knot positions, D_k, known_k, blocked)."""
        c = self.ctx
        pos = self._positions(v0, v_t)
        sk = x + pos
        # the knots' terrain
        d_k, floor_k, known_k, unknown_k = self._knot_terrain(x, sk, s, mean, known, floor, ceil_g)
        # lift: the last knot must also clear the next lift_m (seen part only)
        hi = np.searchsorted(s, min(sk[-1] + self.lift_m, s[min(wall_i, s.size - 1)]), side="right")
        lo = np.searchsorted(s, sk[-1], side="left")
        lift = float(floor[lo:hi].max()) if hi > lo else -math.inf
        stacked = sk[1:] >= sk[-1] - 1e-6  # the last knot, and every knot of a stop
        if hi > lo:  # ... aim at the clearance over what lies within lift_m past it, too
            top = ceil_g[lo:hi][known[lo:hi]]  # known ground only: a free-space bound is no target
            if top.size:
                aim = float(top.max()) + c.clearance_m
                d_k[stacked] = np.where(known_k[stacked], np.maximum(d_k[stacked], aim), aim)
                known_k[stacked] = True
        # blocked: stopped at the wall (nothing known past it, within reach of the stop): climb at the
        # limit until the beam sees over whatever stands there and the wall moves on
        # (a creep below BLOCKED_MPS is a stop: its speed command is a few mm/s, which the speed loop of an
        # airframe with real tilt flies as standing still, so the beam never sees further)
        blocked = v_t < BLOCKED_MPS and limit == "wall" and d_wall <= self.stop_margin + self.lift_m
        if blocked:
            lift = max(lift, p0 + 2.0 * c.max_climb_mps)  # 2 s of climb ahead, every replan
        if math.isfinite(lift):
            floor_k[stacked] = np.maximum(floor_k[stacked], lift)
        y, acc = self._solve(p0, v0z, a_prev, d_k, floor_k, known_k, unknown_k)
        return y, acc, sk, d_k, known_k, blocked

    def _trade_cost(self, p0, y, d_k, known_k, sk, reach) -> float:
        """Squared tracking error (m^2 s) + w_time x time of the plan, up to the along-track ``reach``."""
        upto = known_k & (sk[1:] <= reach + 1e-9)
        e = np.where(upto, p0 + y - np.where(upto, d_k, 0.0), 0.0)
        t = float(np.interp(reach, sk, self._tk_all))
        return float(np.sum(e * e) * self.dt + self.w_time * t)

    def _speed(self, t: float, v0: float, v_t: float) -> float:
        """Braking targets at once; speeding up ramps at ``a_acc`` from the reference (never more than
        ``ramp_lead_s`` of that ramp ahead of the vehicle's own speed)."""
        if v_t <= v0:
            ref = v_t
        else:
            prev = self._speed_ref if self._speed_ref is not None else v0
            prev = min(max(prev, v0), v0 + self.a_acc * self.ramp_lead_s)
            ref = min(v_t, prev + self.a_acc * max(t - self._t_ref, self.ctx.dt_s))
        self._speed_ref, self._t_ref = ref, t
        return float(ref)

    def _profile_s(self, t: float, state: VehicleState) -> np.ndarray:
        vx = state.vx if state.vx > 0.05 else 0.0
        return state.x + vx * (self._knots_t - t)

    def _continue(self, t: float, state: VehicleState) -> Plan:
        alt_ref, climb_ref, _ = self.anchor.at(t + self.lead_s)
        v0 = max(state.vx, 0.0)
        return Plan(
            t=t,
            alt_ref=alt_ref,
            climb_ref=climb_ref,
            speed_ref=self._speed(t, v0, self._v_t),
            s=self._profile_s(t, state),
            alt=self._knots_alt,
            planner=self.name,
        )

    def _knot_terrain(self, x, sk, s, mean, known, floor, ceil_g):
        """(D_k, floor_k, known_k, unknown_k) for knots 1..N at positions ``sk[1:]``."""
        c = self.ctx
        mid = 0.5 * (sk[:-1] + sk[1:])  # knot k (1..N) covers [mid_{k-1}, mid_k]
        edges = mid.copy()
        edges[0] = x  # knot 1 also covers the cells between the vehicle and its own span
        starts = np.minimum(np.searchsorted(s, edges - 1e-9), s.size - 1)
        floor_k = np.maximum.reduceat(floor, starts)
        cnt_k = np.add.reduceat(known, starts, dtype=float)
        h_k = np.add.reduceat(np.where(known, mean, 0.0), starts)
        unknown_k = np.maximum.reduceat(~np.isfinite(ceil_g), starts)
        # stacked knots (a stop) reduce a single cell: give them the cell the vehicle stops over
        known_k = cnt_k > 0
        d_k = np.where(known_k, h_k / np.maximum(cnt_k, 1.0), np.nan) + c.clearance_m
        return d_k, floor_k, known_k, unknown_k

    def _solve(self, p0, v0z, a_prev, d_k, floor_k, known_k, unknown_k):
        c, n = self.ctx, self.n
        mask = known_k.tobytes()
        if mask != self._mask:  # a new Hessian: OSQP refactors, so only when the tracked knots change
            w = np.where(known_k, self.w_track, 1e-6 * self.w_track)
            self._solver.update(Px=2.0 * w, Px_idx=self._p_y_idx)
            self._mask = mask
            self._wk = w
        umask = unknown_k.tobytes()
        if umask != self._umask:
            self._umask = umask
            no_descent = unknown_k.copy()
            no_descent[:-1] |= unknown_k[1:]
            if self.descend_unknown:  # the wall bounds the speed: descending toward it is no risk
                no_descent[:] = False
            self._v_lo = np.where(no_descent, 0.0, -c.max_descent_mps)
        q, lo, hi = self._q, self._l, self._u
        q[:n] = -2.0 * self._wk * np.where(known_k, d_k - p0, 0.0)
        q[self._ia] = -2.0 * (self._w_jerk / self.dt) * a_prev
        lo[0] = hi[0] = v0z * self.dt
        lo[n] = hi[n] = v0z
        lo[2 * n : 3 * n] = np.minimum(self._v_lo, v0z + self.a_up * self._tk)
        hi[2 * n : 3 * n] = np.maximum(c.max_climb_mps, v0z - self.a_dn * self._tk)
        # a floor out of reach is lowered to a little under the climb at the limit (not onto it: a
        # single feasible point is one OSQP cannot find within its tolerance)
        lo[4 * n : 5 * n] = np.minimum(floor_k - p0, self._reachable(v0z) - 0.05 - 0.02 * self._tk)
        self._fast.update(q=q, l=lo, u=hi)
        res = self._fast.solve()
        self.solves += 1
        self.last_status, self.last_iter = res.status, res.iter
        if res.x is None or not np.isfinite(res.x).all() or "solved" not in str(res.status).lower():
            log.warning("envelope: OSQP %s; climbing at the limit", res.status)
            acc = np.where(self._tk <= (c.max_climb_mps - v0z) / self.a_up + self.dt, self.a_up, 0.0)
            return self._rollout(v0z, acc), acc
        # an approximate solution (iteration limit) must not command beyond the limits
        acc = np.clip(res.x[2 * n : 3 * n], -self.a_dn, self.a_up)
        return res.x[:n], acc

"""The safety monitor: it may only make a plan safer, and no missing data can fly the vehicle away.

Each :meth:`Safety.check` takes the planner's :class:`Plan` and returns a possibly modified one:

* ``sensor_lost`` (rangefinder unhealthy/stuck, or no good reading for ``sensor_timeout_s``):
  hold (``speed_scale = 0``) at ``safe_clearance_m`` above the highest known terrain nearby -- climbing
  to it when below, descending to it when above; with no terrain known, at the altitude where the loss
  began (never the current altitude, which would ratchet up with a climbing vehicle); capped by the
  ceiling. After ``terrain_failsafe_s`` more -> ``terrain_failsafe`` with ``action`` =
  ``failsafe_action`` ("hold" / "land"), as ArduPilot's terrain failsafe.
* ``no_ground``: every reading healthy but none a hit (no-returns only: the ground out of the beam's reach)
  -- said once after ``sensor_timeout_s`` ("no ground in reach"); after ``no_ground_s`` of it while the
  vehicle flew less than ``NO_GROUND_PROGRESS`` of the asked speed's distance, ``action`` = "hold": the
  autopilot's own hold. Over ``slope_takeoff`` seeds 2 and 3 (30 % downhill) from a hover at 40 m the 45 deg
  70 m beam meets the ground ~92 m away: ``envelope`` stood still at its start for the whole flight
  (162 s, 0.0 m flown) with no event and no failsafe. ``no_ground_s`` <= 0 disables it.
* ``too_high``: no range while above the ceiling is the vehicle out of the beam's reach, not a lost
  sensor: descend to the ceiling (or the highest known terrain + safe clearance, if lower).
* ``low_clearance`` (clearance above the known terrain below the vehicle < ``min_clearance_m``):
  climb, ``alt_ref >= ground + min_clearance_m + hysteresis_m`` (which is above the current
  altitude), ``climb_ref >= 0``; cleared at ``min_clearance_m + hysteresis_m``.
* always: ceiling ``alt_ref <= min(ceiling_m above the take-off point (the local origin), ground below
  + ceiling_agl_m)`` (the ground when known) and
  ``-max_descent_mps <= climb_ref <= max_climb_mps``, so a sensor gone wild cannot fly the
  vehicle away.
* horizontal slow-down exactly as ArduPilot's WPNAV_TER_MARGIN: with ``e = alt_ref - alt`` and
  ``M = ter_margin_m``, ``speed_scale = clamp(1 - (|e| - M/2) / (M/2), min_speed_scale, 1)``.

With ``seen`` (the beam does not see ahead, :mod:`companion.terrain.lookahead`: the newest seen ground
stands for the ground ahead) "the ground below" is at least the highest ground seen recently, so the
``low_clearance`` floor holds over it while the plan follows the ground under or behind the vehicle.

Every state transition (and the ceiling clamp starting/stopping) yields an event string with
its reason, for the log and STATUSTEXT.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass

from companion.filter.health import SensorHealth
from companion.messages import Plan, VehicleState
from companion.terrain.lookahead import GroundSeen
from companion.terrain.map import TerrainMap

log = logging.getLogger(__name__)

STATES = ("nominal", "low_clearance", "sensor_lost", "too_high", "terrain_failsafe", "no_ground")
# no ground in reach for no_ground_s: hand over when the vehicle flew less than this fraction of the distance
# the asked speed covers in that time (a planner that flies on blind -- ``gaussian`` -- is not stopped)
NO_GROUND_PROGRESS = 0.5
ACTIONS = ("hold", "land")


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    min_clearance_m: float = 10.0  # m; below this above known ground -> climb
    safe_clearance_m: float = 40.0  # m; climb to at least this above the highest known terrain on loss
    sensor_timeout_s: float = 1.0  # s without a good reading -> sensor_lost
    terrain_failsafe_s: float = 5.0  # s of sensor_lost -> terrain_failsafe (action)
    failsafe_action: str = "hold"  # "hold" | "land"
    no_ground_s: float = 10.0  # s of healthy no-returns only (no ground in reach) without progress -> hold
    ceiling_agl_m: float = 120.0  # m above the known ground below
    max_climb_mps: float = 5.0  # m/s, climb_ref upper limit
    max_descent_mps: float = 3.0  # m/s, climb_ref lower limit (as a positive number)
    ter_margin_m: float = 10.0  # m, WPNAV_TER_MARGIN
    min_speed_scale: float = 0.01  # lower clamp of the slow-down factor
    hysteresis_m: float = 2.0  # m, low_clearance exit margin
    below_m: float = 2.0  # m either side of the vehicle: "the ground below"
    near_behind_m: float = 10.0  # m; "nearby" terrain for the sensor-loss climb ...
    near_ahead_m: float = 80.0  # m; ... (covers what the beam has seen ahead)
    range_margin: float = 0.9  # use at most this fraction of the rangefinder's max range
    # never act on stale data
    stale_s: float = 0.1  # s; newest state older than this, or no control cycle for this long = stale: hold
    reengage_s: float = 0.5  # s of fresh data before re-engaging by itself after a stale hold
    # bounded authority (attitude mode): thrust within hover +- these vertical accelerations; false = the
    # vehicle's whole thrust range and no hold-time check (research: the thesis's own controllers)
    bounded_authority: bool = True
    max_accel_up_mps2: float = 6.0  # m/s^2 (1 kg, 9.8 N hover: at most 15.8 N)
    max_accel_down_mps2: float = 6.0  # m/s^2 (1 kg: at least 3.8 N)
    # a target the autopilot holds (its GUID_TIMEOUT / COM_OF_LOSS_T) may build at most this vertical speed
    safe_hold_vz_mps: float = 20.0  # m/s (6 m/s^2: a target may be held 3.3 s; ArduPilot's default is 3 s)
    # the vertical deceleration the autopilot stops a held target's motion with once it times out (ArduPilot
    # WPNAV_ACCEL_Z, 1 m/s^2 by default; PX4's hold is quicker): what a held target may lose counts it
    hold_decel_mps2: float = 1.0  # m/s^2
    ceiling_m: float = 150.0  # m above the take-off point (the local origin); never exceeded
    # attitude mode: does the vehicle follow the attitude sent? (companion.safety.follow) -- if not, for
    # follow_window_s, ask the autopilot for its hold
    follow_check: bool = True
    attitude_tau_s: float = (
        0.2  # s, the autopilot's attitude response (ATC_ANG_PIT_P 4.5 1/s, MC_PITCH_P 6.5)
    )
    follow_tol_deg: float = 5.0  # deg, attitude error beyond the lagged target's (plus tau x its rate)
    follow_window_s: float = 1.0  # s of that error, not closing, before the hold is asked for

    def __post_init__(self):
        if self.failsafe_action not in ACTIONS:
            raise ValueError(
                f"SafetyConfig.failsafe_action must be one of {ACTIONS}, got {self.failsafe_action!r}"
            )


@dataclass(frozen=True, slots=True)
class SafetyDecision:
    plan: Plan  # the plan to fly (possibly modified)
    speed_scale: float  # multiply the forward speed by this (0 = hold)
    state: str  # one of STATES
    action: str | None  # "hold" | "land" | None: ask the autopilot for this mode
    events: tuple[str, ...]  # transitions with reasons (log + STATUSTEXT)


def speed_scale(e: float, margin_m: float, min_scale: float = 0.01) -> float:
    """ArduPilot WPNAV_TER_MARGIN slow-down: ``clamp(1 - (|e| - M/2)/(M/2), min_scale, 1)``."""
    half = margin_m / 2.0
    return min(max(1.0 - (abs(e) - half) / half, min_scale), 1.0)


def speed_to_fly(decision: SafetyDecision, holding: bool) -> float:
    """The forward-speed factor to fly: 0 once the mission is over or a failsafe asked for a hold (the
    vehicle waits in place for the autopilot's mode switch), else the decision's slow-down."""
    return 0.0 if holding else decision.speed_scale


class Safety:
    def __init__(
        self, cfg: SafetyConfig | None, clearance_m: float, tilt_rad: float, max_range_m: float,
        speed_mps: float | None = None,
    ):  # fmt: skip
        """``speed_mps``: the asked speed (the ``no_ground`` hand-over's progress); None: any progress."""
        self.cfg = cfg or SafetyConfig()
        self.speed_mps = speed_mps
        self.clearance_m = clearance_m
        self.tilt_rad = tilt_rad
        self.max_range_m = max_range_m
        self.reset()

    def reset(self) -> None:
        self.state = "nominal"
        self._lost_since: float | None = None
        self._lost_alt = 0.0
        self._ceiling = False
        self._hits: int | None = None  # the map's hit count at the newest hit seen
        self._blind_since: float | None = None  # no hit since (healthy readings only)
        self._blind_x = 0.0
        self._blind_said = False
        self._blind_flown = 0.0
        self.no_ground_why: str | None = None  # set when it handed over: no ground in reach

    # --- start check --------------------------------------------------------------------------
    def start_check(self) -> list[str]:
        """Problems that must stop a take-off (empty list = fine)."""
        c, p = self.cfg, []
        if not 0.0 <= self.tilt_rad < math.radians(80):
            p.append(f"beam tilt {math.degrees(self.tilt_rad):.1f} deg must be in [0, 80) deg")
        else:
            need = self.clearance_m / math.cos(self.tilt_rad)
            usable = c.range_margin * self.max_range_m
            if need >= usable:
                p.append(
                    f"clearance {self.clearance_m:.1f} m at tilt {math.degrees(self.tilt_rad):.1f} deg "
                    f"needs a range of {need:.1f} m, more than {c.range_margin:.0%} of the rangefinder's max "
                    f"{self.max_range_m:.1f} m ({usable:.1f} m)"
                )
        if not 0.0 < c.min_clearance_m < self.clearance_m:
            p.append(
                f"min_clearance {c.min_clearance_m:.1f} m must be in (0, clearance {self.clearance_m:.1f} m)"
            )
        if c.safe_clearance_m < c.min_clearance_m:
            p.append(
                f"safe_clearance {c.safe_clearance_m:.1f} m is below min_clearance {c.min_clearance_m:.1f} m"
            )
        top = max(self.clearance_m, c.safe_clearance_m)
        if c.ceiling_agl_m <= top:
            p.append(
                f"ceiling {c.ceiling_agl_m:.1f} m AGL must be above the clearance "
                f"and the safe clearance ({top:.1f} m)"
            )
        if c.ceiling_m <= top:
            p.append(f"ceiling {c.ceiling_m:.1f} m above take-off must be above {top:.1f} m")
        if c.stale_s <= 0 or c.reengage_s < 0:
            p.append("stale_s must be > 0 and reengage_s >= 0")
        if c.max_accel_up_mps2 <= 0 or not 0 < c.max_accel_down_mps2 < 9.8 or c.safe_hold_vz_mps <= 0:
            p.append("max_accel_up_mps2 > 0, max_accel_down_mps2 in (0, g) and safe_hold_vz_mps > 0 needed")
        if c.attitude_tau_s <= 0 or c.follow_tol_deg <= 0 or c.follow_window_s <= 0:
            p.append("attitude_tau_s, follow_tol_deg and follow_window_s must be > 0")
        if c.hold_decel_mps2 <= 0:
            p.append("hold_decel_mps2 must be > 0")
        if c.max_climb_mps <= 0 or c.max_descent_mps <= 0:
            p.append("max_climb_mps and max_descent_mps must be > 0")
        if c.ter_margin_m <= 0 or not 0.0 < c.min_speed_scale <= 1.0:
            p.append("ter_margin_m must be > 0 and min_speed_scale in (0, 1]")
        if not math.isfinite(c.no_ground_s):
            p.append("no_ground_s must be a number (<= 0 disables)")
        if c.sensor_timeout_s <= 0 or c.terrain_failsafe_s <= 0:
            p.append("sensor_timeout_s and terrain_failsafe_s must be > 0")
        return p

    # --- per cycle ----------------------------------------------------------------------------
    def check(
        self, t: float, state: VehicleState, plan: Plan, health: SensorHealth, terrain: TerrainMap,
        seen: GroundSeen | None = None,
    ) -> SafetyDecision:  # fmt: skip
        """``seen``: the beam does not see ahead (module doc), None when it does."""
        c = self.cfg
        events: list[str] = []
        ground = self._ground_below(state.x, terrain)
        if seen is not None:  # no look-ahead: the floor holds over the highest ground seen recently
            ground = seen.highest if ground is None else max(ground, seen.highest)
        lost_reason = self._lost_reason(t, health)
        alt_ref, climb_ref = plan.alt_ref, plan.climb_ref
        action = None
        # the absolute ceiling above the take-off point (the local origin), and the one above the ground
        ceiling = c.ceiling_m if ground is None else min(c.ceiling_m, ground + c.ceiling_agl_m)

        if lost_reason is not None:
            if self._lost_since is None:
                self._lost_since = t
                self._lost_alt = state.alt
            lost_for = t - self._lost_since
            high = self._highest_nearby(state.x, terrain)
            # at most the highest known terrain + the safe clearance (or, with none known, the altitude
            # where the loss began): never the current altitude, which would ratchet up with a fly-away
            target = self._lost_alt if high is None else high + c.safe_clearance_m
            alt_ref = min(target, ceiling)
            climb_ref = self._toward(alt_ref, state.alt)
            if state.alt > ceiling:
                new = "too_high"  # out of the beam's reach because too high: come down, no failsafe
            elif lost_for >= c.terrain_failsafe_s:
                new = "terrain_failsafe"
                action = c.failsafe_action
            else:
                new = "sensor_lost"
            scale = 0.0
            clear = None
        else:
            if self._lost_since is not None:
                events.append(f"rangefinder recovered after {t - self._lost_since:.1f} s")
            self._lost_since = None
        blind = self._blind(t, state, terrain, lost_reason is not None, events)
        if blind is not None:
            new, action, scale, lost_for = "no_ground", "hold", 0.0, blind
            alt_ref, climb_ref, clear = state.alt, 0.0, None
        elif lost_reason is None:
            if alt_ref > ceiling:
                alt_ref = ceiling
                climb_ref = min(climb_ref, self._toward(ceiling, state.alt))
            clear = None if ground is None else state.alt - ground
            floor = None if ground is None else ground + c.min_clearance_m + c.hysteresis_m
            low = clear is not None and (
                clear < c.min_clearance_m
                or (self.state == "low_clearance" and clear < c.min_clearance_m + c.hysteresis_m)
            )
            if low:
                alt_ref = max(alt_ref, floor, state.alt)
                climb_ref = max(climb_ref, 0.0)
                new = "low_clearance"
            else:
                new = "nominal"
            lost_for = 0.0
            climb_ref = min(max(climb_ref, -c.max_descent_mps), c.max_climb_mps)
            scale = speed_scale(alt_ref - state.alt, c.ter_margin_m, c.min_speed_scale)

        clamped = plan.alt_ref > ceiling
        if clamped != self._ceiling:
            above = (
                f"{c.ceiling_m:.0f} m above take-off"
                if ground is None or c.ceiling_m <= ground + c.ceiling_agl_m
                else f"{c.ceiling_agl_m:.0f} m above ground {ground:.1f} m"
            )
            events.append(
                f"ceiling: alt_ref {plan.alt_ref:.1f} m clamped to {ceiling:.1f} m ({above})"
                if clamped
                else "ceiling: no longer clamping"
            )
            self._ceiling = clamped
        if new != self.state:
            why = self._why(new, lost_reason, lost_for, action, alt_ref, clear)
            if new == "no_ground":
                self.no_ground_why = why  # the mission's verdict says it (a failure: companion.app)
            events.append(f"safety {self.state} -> {new}: {why}")
            log.info("safety %s -> %s: %s", self.state, new, why)
            self.state = new
        if alt_ref != plan.alt_ref or climb_ref != plan.climb_ref:
            plan = dataclasses.replace(plan, alt_ref=alt_ref, climb_ref=climb_ref)
        return SafetyDecision(plan=plan, speed_scale=scale, state=new, action=action, events=tuple(events))

    # --- internals ----------------------------------------------------------------------------
    def _why(
        self, new: str, lost_reason: str | None, lost_for: float, action: str | None, alt_ref: float, clear
    ) -> str:
        """The reason of a transition to ``new`` (formatted only when the state changes)."""
        c = self.cfg
        if new == "terrain_failsafe":
            return f"{lost_reason} for {lost_for:.1f} s >= {c.terrain_failsafe_s:.1f} s: {action}"
        if new == "sensor_lost":
            return f"{lost_reason}: hold at {alt_ref:.1f} m (highest known terrain + safe clearance)"
        if new == "no_ground":
            return (
                f"no ground in reach of the {self.max_range_m:g} m beam for {lost_for:.1f} s >= "
                f"{c.no_ground_s:g} s (every reading a no-return), {self._blind_flown:.1f} m flown: hold"
            )
        if new == "too_high":
            return f"{lost_reason} above the ceiling: too high, descend to {alt_ref:.1f} m"
        if new == "low_clearance":
            return f"clearance {clear:.1f} m < min {c.min_clearance_m:.1f} m: climb to {alt_ref:.1f} m"
        return "clearance ok" if clear is None else f"clearance {clear:.1f} m ok"

    def _blind(
        self, t: float, state: VehicleState, terrain: TerrainMap, lost: bool, events: list
    ) -> float | None:
        """Seconds without a hit (healthy readings, no-returns only) once that is ``no_ground_s`` without the
        progress ``NO_GROUND_PROGRESS`` asks (then: hand over, ``no_ground``); None before, or on any hit."""
        c = self.cfg
        if c.no_ground_s <= 0:
            return None
        hits = terrain.hits
        # a hit, a lost sensor (its own failsafe) or ground known about the vehicle: not blind (the map's
        # window searched only when no hit came: a flight seeing the ground pays one comparison a cycle)
        if lost or hits != self._hits or self._highest_nearby(state.x, terrain) is not None:
            self._hits, self._blind_since, self._blind_said = hits, None, False
            return None
        if self._blind_since is None:
            self._blind_since, self._blind_x = t, state.x
            return None
        blind_for = t - self._blind_since
        self._blind_flown = flown = state.x - self._blind_x
        if not self._blind_said and blind_for >= c.sensor_timeout_s:
            self._blind_said = True
            events.append(
                f"no ground in reach: every reading of the {self.max_range_m:g} m beam a no-return for "
                f"{blind_for:.1f} s ({flown:.1f} m flown); hold after {c.no_ground_s:g} s without progress"
            )
        if self.state == "no_ground":
            return blind_for  # handed over: stay so
        if blind_for < c.no_ground_s:
            return None
        need = 0.0 if self.speed_mps is None else NO_GROUND_PROGRESS * self.speed_mps * blind_for
        if self.speed_mps is not None and flown >= need:
            return None  # flying on without the ground (a planner that does): not stopped here
        return blind_for

    def _toward(self, alt_ref: float, alt: float) -> float:
        """Climb rate (m/s) toward ``alt_ref``: 1/s of the error, within the climb/descent limits."""
        return min(max(alt_ref - alt, -self.cfg.max_descent_mps), self.cfg.max_climb_mps)

    def _lost_reason(self, t: float, health: SensorHealth) -> str | None:
        if health.stuck:
            return f"rangefinder stuck ({health.reason})"
        if not health.healthy:
            return f"rangefinder {health.state} ({health.reason})"
        if health.last_good_t is None:
            return "rangefinder: no good reading"
        if t - health.last_good_t > self.cfg.sensor_timeout_s:
            return f"rangefinder stale: last good reading {t - health.last_good_t:.2f} s ago"
        return None

    def _ground_below(self, x: float, terrain: TerrainMap) -> float | None:
        """Highest sample seen within ``below_m`` of the vehicle (conservative), None if unknown."""
        return terrain.highest(x - self.cfg.below_m, x + self.cfg.below_m)

    def _highest_nearby(self, x: float, terrain: TerrainMap) -> float | None:
        return terrain.highest(x - self.cfg.near_behind_m, x + self.cfg.near_ahead_m)

"""Was the mission flown as asked? One definition for the companion's own verdict and every tool's metrics.

A mission flown to its end is still a failure when, from the engagement to the end of the mission:

* **below the floor**: the clearance went below ``[safety] min_clearance_m`` (the floor the companion's
  safety monitor climbs from; ground contact is the worst case of it);
* **too high**: the clearance stayed more than ``high_band_m(c*) = max(HIGH_BAND_MIN_M, HIGH_BAND_FRACTION
  c*)`` above the asked clearance ``c*`` for longer than ``HIGH_MAX_S`` at a stretch (a spraying drone
  asked for 3 m and flying at 6 m sprays nothing where it should; a survey at 1.5 x its height has the
  wrong ground resolution): 2 m at 3 m, 2.5 m at 5 m, 20 m at 40 m;
* **slow**: its cruise speed -- along-track distance over time from first reaching ``SPEED_FRACTION`` of
  the asked speed to the end, so the acceleration from rest is not held against it -- is below
  ``SPEED_FRACTION`` of the asked speed, or it never got there; or, given the vehicle's acceleration, the
  whole mission took longer than the time to fly it -- from the speed at the engagement, accelerating at
  that rate to the asked speed, then at it -- divided by ``SPEED_FRACTION`` (a mission that crawled, or
  held, before it first got up to speed). A planner that slows because its beam cannot see far enough at
  this clearance kept the vehicle safe, and still did not fly the mission asked. When the vehicle spent
  at least ``TILT_BOUND_FRACTION`` of the mission within ``TILT_NEAR_RAD`` of the autopilot's own tilt
  limit (``ANGLE_MAX`` / ``MPC_TILTMAX_AIR``), the reason says so: the asked speed is more than the
  vehicle flies (PX4 SIH at 10 m/s: 45 deg of tilt held for the whole cruise at 9.2-9.9 m/s).

A **route** (a mission's legs, :meth:`Verdict.leg` called as each begins; a single line calls it never and
is judged exactly as above) is judged by its legs, since a vehicle that must stop and turn at each corner
cannot cruise at the asked speed over the whole route. Each leg has an ideal time (:func:`leg_ideal`): from
the along-track speed of its first sample, accelerating at ``accel_mps2`` to the asked speed (or as far as
the leg allows), holding it, and braking at ``CORNER_ACCEL_FRACTION`` of ``accel_mps2`` to arrive at its end
at ``CORNER_SPEED_MPS`` -- the corner slow-down the pipeline flies (:func:`companion.pipeline.corner_speed`,
its constants imported: 1.5 m/s at 0.75 x the comfort acceleration) -- and, where the next leg turns, the
corner (:func:`corner_s`): the stop from ``CORNER_SPEED_MPS`` at that deceleration, the heading change at
``TURN_YAW_RATE_RAD_S`` and ``TURN_SETTLE_S``. A route is **slow** when

* a leg long enough that its ideal profile flies ``SPEED_FRACTION`` of the asked speed for at least
  ``LEG_CRUISE_MIN_S`` (1 s) did not fly at it:
  its own cruise -- along-track distance over time from first reaching that speed on the leg to where the
  corner's slow-down takes the ideal below it (``leg_cruise_end_m``) -- is below it, or it never got there
  before that point (the reason names the first such leg: "slow: leg 4 of 12 ..."); or
* the route took longer than the sum of its legs' ideal times divided by ``SPEED_FRACTION`` (the reason
  names the leg that took the most beyond its ideal: a corner held 20 s, a leg crept over).

Where the numbers come from: ``accel_mps2`` is the airframe's comfort acceleration the planners fly
(``[vehicle]`` ``max_accel_mps2``, 4 m/s^2 for ``realistic``); ``CORNER_SPEED_MPS`` and
``CORNER_ACCEL_FRACTION`` are the pipeline's; ``TURN_YAW_RATE_RAD_S`` 45 deg/s is PX4's default
``MPC_YAWRAUTO_MAX`` and the bundled SITL's yaw slew for both flavors (``sitl.autopilot.core``
``YAW_SLEW_RAD_S``), the slowest of the defaults a turn can meet (ArduCopter's ``ATC_SLEW_YAW`` is 6000
cdeg/s = 60 deg/s, its ``ATC_RATE_Y_MAX`` 0 = no limit; PX4's ``MC_YAWRATE_MAX`` 200 deg/s): the companion
reads no yaw rate from the autopilot or the airframe file, so the ideal asks no turn faster than any
default autopilot gives; ``TURN_SETTLE_S`` 0.5 s is an allowance (stated, not measured) for the position
loop to settle within the mission's ``TURN_CROSS_M`` / ``TURN_CROSS_MPS`` of the new line before the
companion flies on. A vehicle that turns while it brakes (position output's early turn) can beat a
corner's ideal; one that stops and turns in place meets it.

The companion judges its own flight with it (the clearance it measures above the map's ground under it,
``VERDICT_BELOW_M``; its along-track progress and speed: ``companion run`` exits 1 and says why);
``tools.metrics`` judges the truth log with it. The reasons are in that order of severity;
:meth:`Verdict.failure` gives the first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.pipeline import CORNER_ACCEL_FRACTION, CORNER_SPEED_MPS

HIGH_BAND_FRACTION = (
    0.5  # of the asked clearance: above c* by more than this (or HIGH_BAND_MIN_M) is too high
)
HIGH_BAND_MIN_M = 2.0  # m, the band's least width (low clearances: the beam's noise alone is +-0.5 m)
HIGH_MAX_S = 5.0  # s at a stretch above the band: a longer stretch is a failure
SPEED_FRACTION = 0.9  # of the asked speed: the cruise must reach and keep it
# the companion's clearance: its altitude above the mean of the map's cells within this of it along track
# (the best estimate of the ground under it, not the safety monitor's conservative highest sample: a face
# just ahead, or one noisy sample, is not the ground below)
VERDICT_BELOW_M = 0.5  # m
TILT_NEAR_RAD = math.radians(2.0)  # a tilt this close to the autopilot's limit is at it
TILT_BOUND_FRACTION = 0.5  # of the mission's time at the tilt limit: the speed was the vehicle's limit
# a route's corners (module docstring): the yaw rate a turn is flown at (PX4 MPC_YAWRAUTO_MAX's default, the
# SITL's slew for both flavors; ArduCopter ATC_SLEW_YAW 60 deg/s, PX4 MC_YAWRATE_MAX 200 deg/s are faster),
# and the allowance for settling onto the new line (companion.mission TURN_CROSS_M / TURN_CROSS_MPS)
TURN_YAW_RATE_RAD_S = math.radians(45.0)
TURN_SETTLE_S = 0.5  # s
TURN_MIN_RAD = math.radians(1.0)  # a heading change below this is no corner: flown through, no stop
# a leg is judged on its own cruise when its ideal is at SPEED_FRACTION for at least this long: one that just
# touches it (the ideal's peak at 90 %) is reached by no vehicle with a lag, and is judged by the time only
LEG_CRUISE_MIN_S = 1.0  # s
LEG_END_TOL_M = 0.5  # m: a leg whose samples reach this close to its length was flown to its end


def high_band_m(clearance_m: float) -> float:
    """How far above the asked clearance the vehicle may fly (for at most ``HIGH_MAX_S`` at a stretch)."""
    return max(HIGH_BAND_MIN_M, HIGH_BAND_FRACTION * clearance_m)


def leg_ideal(d: float, v0: float, v: float, a: float, brake: bool = True) -> tuple[float, float]:
    """(s, peak m/s) of the ideal profile over ``d`` m: from ``v0`` (at most ``v``), accelerating at ``a`` to
    ``v`` (or as far as ``d`` allows), holding it and -- ``brake`` -- braking at ``CORNER_ACCEL_FRACTION``
    ``a`` to arrive at ``d`` with ``CORNER_SPEED_MPS`` (never faster than what brakes to it, as the pipeline
    holds the speed: :func:`companion.pipeline.corner_speed`); without ``brake`` the single line's ideal."""
    d, v0 = max(d, 0.0), min(max(v0, 0.0), v)
    if not brake:
        ramp = (v * v - v0 * v0) / (2 * a)
        if d >= ramp:
            return (v - v0) / a + (d - ramp) / v, v
        ve = math.sqrt(v0 * v0 + 2 * a * d)
        return (ve - v0) / a, ve
    b, vc = CORNER_ACCEL_FRACTION * a, min(CORNER_SPEED_MPS, v)
    if v0 * v0 + 2 * a * d <= vc * vc:  # too short to get up to the corner speed: accelerating all along
        ve = math.sqrt(v0 * v0 + 2 * a * d)
        return (ve - v0) / a, ve
    if v0 * v0 >= vc * vc + 2 * b * d:  # above the slow-down already: braking all along
        ve = math.sqrt(v0 * v0 - 2 * b * d)
        return (v0 - ve) / b, v0
    vp = math.sqrt((2 * a * b * d + b * v0 * v0 + a * vc * vc) / (a + b))  # up at a, down at b: no hold
    if vp <= v:
        return (vp - v0) / a + (vp - vc) / b, vp
    up, down = (v * v - v0 * v0) / (2 * a), (v * v - vc * vc) / (2 * b)
    return (v - v0) / a + (d - up - down) / v + (v - vc) / b, v


def leg_cruise_end_m(length_m: float, v: float, a: float) -> float:
    """m along a leg of ``length_m`` where the corner's slow-down at ``CORNER_ACCEL_FRACTION`` ``a`` takes the
    ideal below ``SPEED_FRACTION`` of ``v``: a leg's cruise is judged up to there."""
    vf, vc = SPEED_FRACTION * v, min(CORNER_SPEED_MPS, v)
    return length_m - max(vf * vf - vc * vc, 0.0) / (2 * CORNER_ACCEL_FRACTION * a)


def corner_s(turn_rad: float, a: float) -> float:
    """s the ideal spends at a corner whose heading changes by ``turn_rad``: the stop from
    ``CORNER_SPEED_MPS`` at ``CORNER_ACCEL_FRACTION`` ``a``, the turn at ``TURN_YAW_RATE_RAD_S``, then
    ``TURN_SETTLE_S``; 0 below ``TURN_MIN_RAD`` (flown through)."""
    turn = abs(math.remainder(turn_rad, math.tau))
    if turn < TURN_MIN_RAD:
        return 0.0
    return CORNER_SPEED_MPS / (CORNER_ACCEL_FRACTION * a) + turn / TURN_YAW_RATE_RAD_S + TURN_SETTLE_S


@dataclass
class Leg:
    """One leg of a route as the verdict saw it (:meth:`Verdict.leg`)."""

    number: int  # 1-based, as the mission counts it (of ``count``)
    count: int
    length_m: float
    heading_rad: float
    start_m: float  # the mission's along-track distance where the leg begins (its s = 0)
    first: tuple[float, float, float] | None = None  # (t, s, speed) of its first sample
    last: tuple[float, float] | None = None  # (t, s) of its last sample
    cruise_from: tuple[float, float] | None = None  # (t, s) of first reaching SPEED_FRACTION before the end
    cruise_to: tuple[float, float] | None = None  # (t, s) of the last sample up to leg_cruise_end_m
    cruise_speed_at_from: float = 0.0  # the speed of the first sample at SPEED_FRACTION
    turn_rad: float = 0.0  # the heading change at its end (to the next leg; 0 for the last)
    end_t: float | None = None  # t of the next leg's first sample (None: the route's last leg so far)

    @property
    def flown_m(self) -> float:
        return 0.0 if self.first is None else self.last[1] - self.first[1]

    @property
    def to_end(self) -> bool:
        """Its samples reached its end (a re-engagement can end a leg early: then no corner)."""
        return self.last is not None and self.last[1] - self.start_m >= self.length_m - LEG_END_TOL_M

    def ideal(self, v: float, a: float) -> tuple[float, float]:
        """(s, peak m/s): the ideal over the distance its samples flew, and its corner (module docstring)."""
        if self.first is None:
            return 0.0, 0.0
        t, peak = leg_ideal(self.flown_m, self.first[2], v, a, brake=self.to_end)
        return t + (corner_s(self.turn_rad, a) if self.to_end and self.end_t is not None else 0.0), peak

    def judged(self, v: float, a: float) -> bool:
        """Flown to its end, and long enough that its ideal profile (from its first sample) flies at least
        ``SPEED_FRACTION`` of ``v`` for ``LEG_CRUISE_MIN_S`` before the corner's slow-down."""
        if self.first is None or not self.to_end:
            return False
        vf, v0 = SPEED_FRACTION * v, min(max(self.first[2], 0.0), v)
        reach = self.first[1] - self.start_m + max(vf * vf - v0 * v0, 0.0) / (2 * a)
        return leg_cruise_end_m(self.length_m, v, a) - reach >= vf * LEG_CRUISE_MIN_S

    def cruise_speed_mps(self) -> float:
        """Along-track distance over time from first reaching ``SPEED_FRACTION`` to its cruise's end (the
        speed of that sample when it is the last one there); 0 when it never got there."""
        if self.cruise_from is None:
            return 0.0
        (t0, s0), (t1, s1) = self.cruise_from, self.cruise_to
        return (s1 - s0) / (t1 - t0) if t1 > t0 else self.cruise_speed_at_from

    def time_s(self) -> float:
        """From its first sample to the next leg's first (its corner), or to its own last sample."""
        if self.first is None:
            return 0.0
        return (self.end_t if self.end_t is not None else self.last[0]) - self.first[0]


class Verdict:
    """Fed the mission's samples in time order (:meth:`add`), from the engagement to its end; then
    :meth:`failure` (None: flown as asked) and :meth:`summary`."""

    def __init__(
        self,
        clearance_m: float,
        floor_m: float,
        speed_mps: float | None = None,
        accel_mps2: float | None = None,
        tilt_limit_rad: float | None = None,
    ):
        """``accel_mps2``: the vehicle's along-track acceleration (the planners' comfort limit); None: the
        mission's time is not judged, only the cruise. ``tilt_limit_rad``: the autopilot's own tilt limit
        (None: not known; a slow flight is then not explained by it)."""
        self.accel_mps2 = None if accel_mps2 is None or accel_mps2 <= 0 else float(accel_mps2)
        self.tilt_limit_rad = None if tilt_limit_rad is None or tilt_limit_rad <= 0 else float(tilt_limit_rad)
        self.at_tilt_limit_s = 0.0  # time within TILT_NEAR_RAD of it
        self._first: tuple[float, float, float] | None = None  # (t, s, speed) of the first sample
        self.clearance_m = float(clearance_m)
        self.floor_m = float(floor_m)
        self.speed_mps = None if speed_mps is None else float(speed_mps)
        self.band_m = high_band_m(self.clearance_m)
        self.min_clear: float | None = None
        self.min_at: tuple[float, float] | None = None  # (t, s) of the lowest clearance
        self.high_s = 0.0  # the longest stretch above the band so far
        self.high_at: tuple[float, float] | None = None  # (t, s) where that stretch began
        self._high_from: tuple[float, float] | None = None
        self._cruise_from: tuple[float, float] | None = None  # (t, s) of first reaching SPEED_FRACTION
        self._last: tuple[float, float] | None = None
        self.legs: list[Leg] = []  # a route's legs (leg()); empty: a single line

    def leg(
        self,
        length_m: float,
        heading_rad: float,
        start_m: float | None = None,
        number: int | None = None,
        count: int | None = None,
    ) -> None:
        """A route's next leg begins: the samples from now on are its own. ``length_m`` its length,
        ``heading_rad`` its heading (the corner before it turns by the change from the last leg's),
        ``start_m`` the along-track progress ``s`` where it begins (None: the last sample's), ``number`` /
        ``count`` how the reasons name it (default: the legs given so far). Needs the asked speed's
        acceleration (``accel_mps2``) when a speed is asked: raises ValueError without it."""
        if self.speed_mps and self.accel_mps2 is None:
            raise ValueError(
                "a route's legs are judged with the vehicle's acceleration: accel_mps2 is needed"
            )
        if not (math.isfinite(length_m) and length_m > 0):
            raise ValueError(f"a leg's length must be > 0 m, got {length_m}")
        if self.legs:
            prev = self.legs[-1]
            prev.turn_rad = math.remainder(heading_rad - prev.heading_rad, math.tau)
        if start_m is None:
            start_m = 0.0 if self._last is None else self._last[1]
        n = len(self.legs) + 1
        self.legs.append(
            Leg(n if number is None else number, n if count is None else count, float(length_m),
                float(heading_rad), float(start_m))
        )  # fmt: skip

    def _leg_sample(self, t: float, s: float, speed: float) -> None:
        leg = self.legs[-1]
        if leg.first is None:
            leg.first = (t, s, max(speed, 0.0))
            if len(self.legs) > 1 and self.legs[-2].end_t is None:
                self.legs[-2].end_t = t
        leg.last = (t, s)
        if not self.speed_mps:
            return
        end = leg.start_m + leg_cruise_end_m(leg.length_m, self.speed_mps, self.accel_mps2)
        if s > end:
            return
        if leg.cruise_from is None and speed >= SPEED_FRACTION * self.speed_mps:
            leg.cruise_from, leg.cruise_speed_at_from = (t, s), speed
        if leg.cruise_from is not None:
            leg.cruise_to = (t, s)

    def add(
        self, t: float, s: float, clearance: float | None, speed: float, tilt: float | None = None
    ) -> None:
        """One sample: time ``t`` (s), along-track progress ``s`` (m), the clearance (m; None: not known
        now -- it neither starts nor ends a stretch above the band), the along-track speed (m/s), the
        vehicle's tilt from level (rad; the time since the last sample counts at the limit when it is)."""
        lim = self.tilt_limit_rad
        if (
            lim is not None
            and tilt is not None
            and self._last is not None
            and abs(tilt) >= lim - TILT_NEAR_RAD
        ):
            self.at_tilt_limit_s += max(t - self._last[0], 0.0)
        if clearance is not None and math.isfinite(clearance):
            if self.min_clear is None or clearance < self.min_clear:
                self.min_clear, self.min_at = clearance, (t, s)
            if clearance > self.clearance_m + self.band_m:
                if self._high_from is None:
                    self._high_from = (t, s)
                if t - self._high_from[0] > self.high_s:
                    self.high_s, self.high_at = t - self._high_from[0], self._high_from
            else:
                self._high_from = None
        if self._cruise_from is None and self.speed_mps and speed >= SPEED_FRACTION * self.speed_mps:
            self._cruise_from = (t, s)
        if self._first is None:
            self._first = (t, s, max(speed, 0.0))
        self._last = (t, s)
        if self.legs:
            self._leg_sample(t, s, speed)

    @property
    def ideal_s(self) -> float | None:
        """The time the mission flown so far takes a vehicle that leaves at the engagement's speed,
        accelerates at ``accel_mps2`` to the asked speed and holds it (None without both); a route: the sum
        of its legs' ideal times (:meth:`Leg.ideal`, the corners' included)."""
        if self._first is None or self._last is None or not self.speed_mps or self.accel_mps2 is None:
            return None
        if self.legs:
            return sum(leg.ideal(self.speed_mps, self.accel_mps2)[0] for leg in self.legs)
        d, v0, v, a = (
            self._last[1] - self._first[1],
            min(self._first[2], self.speed_mps),
            self.speed_mps,
            self.accel_mps2,
        )
        ramp = (v * v - v0 * v0) / (2 * a)
        if d >= ramp:
            return (v - v0) / a + (d - ramp) / v
        return (-v0 + math.sqrt(v0 * v0 + 2 * a * max(d, 0.0))) / a

    @property
    def cruise_speed_mps(self) -> float:
        """Along-track distance over time from first reaching ``SPEED_FRACTION`` of the asked speed to the
        last sample; 0 when it never got there."""
        if self._cruise_from is None or self._last is None or self._last[0] <= self._cruise_from[0]:
            return 0.0
        return (self._last[1] - self._cruise_from[1]) / (self._last[0] - self._cruise_from[0])

    @property
    def tilt_bound(self) -> str | None:
        """``at the autopilot's N deg tilt limit for T of D s`` when the vehicle spent at least
        ``TILT_BOUND_FRACTION`` of the mission there (its speed was the vehicle's, not the plan's), else None.
        Part of a "slow" reason; said on its own when the cruise was still fast enough to pass."""
        took = None if self._first is None else self._last[0] - self._first[0]
        if not took or self.tilt_limit_rad is None or self.at_tilt_limit_s < TILT_BOUND_FRACTION * took:
            return None
        return (
            f"at the autopilot's {math.degrees(self.tilt_limit_rad):.0f} deg tilt limit for "
            f"{self.at_tilt_limit_s:.1f} of {took:.1f} s"
        )

    def reasons(self) -> list[str]:
        """Every way the mission was not flown as asked, most severe first (empty: it was)."""
        out = []
        if self.min_clear is not None and self.min_clear < self.floor_m:
            t, s = self.min_at
            out.append(
                f"below the floor: clearance {self.min_clear:.2f} m < min {self.floor_m:g} m "
                f"at {s:.1f} m, t = {t:.2f} s"
            )
        ideal = self.ideal_s
        took = None if self._first is None else self._last[0] - self._first[0]
        bound = "" if (tilt := self.tilt_bound) is None else f"; {tilt}: more than this vehicle flies"
        n_before = len(out)
        if self.speed_mps and self.legs:
            slow = self._route_slow(took, ideal)
            if slow:
                out.append(slow)
        elif self.speed_mps:
            v = self.cruise_speed_mps
            if ideal is not None and took > ideal / SPEED_FRACTION and v >= SPEED_FRACTION * self.speed_mps:
                out.append(
                    f"slow: took {took:.1f} s for {self._last[1] - self._first[1]:.1f} m, more than "
                    f"{ideal:.1f} s (at {self.speed_mps:g} m/s after accelerating at "
                    f"{self.accel_mps2:g} m/s^2) / {SPEED_FRACTION:.0%}"
                )
            elif v < SPEED_FRACTION * self.speed_mps:
                out.append(
                    f"slow: cruised {v:.2f} m/s of the asked {self.speed_mps:g} m/s "
                    f"(at least {SPEED_FRACTION:.0%} needed)"
                    if v > 0
                    else f"slow: never reached {SPEED_FRACTION:.0%} of the asked {self.speed_mps:g} m/s"
                )
        if len(out) > n_before:
            out[-1] += bound
        if self.high_s > HIGH_MAX_S:
            t, s = self.high_at
            out.append(
                f"too high: more than {self.band_m:g} m above the asked {self.clearance_m:g} m for "
                f"{self.high_s:.1f} s (at most {HIGH_MAX_S:g} s) from {s:.1f} m, t = {t:.2f} s"
            )
        return out

    def _route_slow(self, took: float | None, ideal: float | None) -> str | None:
        """A route's "slow" reason (module docstring), None when its legs and its time were fast enough."""
        v, a = self.speed_mps, self.accel_mps2
        for leg in self.legs:
            if not leg.judged(v, a):
                continue
            c = leg.cruise_speed_mps()
            if c >= SPEED_FRACTION * v:
                continue
            name = f"leg {leg.number} of {leg.count} ({leg.length_m:.1f} m)"
            end = leg_cruise_end_m(leg.length_m, v, a)
            if c > 0:
                return (
                    f"slow: {name} cruised {c:.2f} of the asked {v:g} m/s (at least {SPEED_FRACTION:.0%} "
                    f"needed up to its corner's slow-down at {end:.1f} m)"
                )
            return (
                f"slow: {name} never reached {SPEED_FRACTION:.0%} of the asked {v:g} m/s before its "
                f"corner's slow-down at {end:.1f} m"
            )
        if took is None or ideal is None or took <= ideal / SPEED_FRACTION:
            return None
        flown = [leg for leg in self.legs if leg.first is not None]
        worst = max(flown, key=lambda g: g.time_s() - g.ideal(v, a)[0])
        d = self._last[1] - self._first[1]
        return (
            f"slow: took {took:.1f} s for the route ({len(flown)} legs, {d:.1f} m), more than {ideal:.1f} s "
            f"(its legs at {v:g} m/s after accelerating at {a:g} m/s^2, their corners' stops and turns) / "
            f"{SPEED_FRACTION:.0%}; the most beyond its own on leg {worst.number} of {worst.count}: "
            f"{worst.time_s():.1f} s against {worst.ideal(v, a)[0]:.1f} s"
        )

    def failure(self) -> str | None:
        """The most severe reason the mission was not flown as asked, None when it was."""
        r = self.reasons()
        return r[0] if r else None

    def summary(self) -> dict:
        tilt = {} if self.tilt_limit_rad is None else {"at_tilt_limit_s": self.at_tilt_limit_s}
        return (
            tilt
            | {
                "floor_m": self.floor_m,
                "below_floor": self.min_clear is not None and self.min_clear < self.floor_m,
                "high_band_m": self.band_m,
                "longest_high_s": self.high_s,
                "cruise_speed_mps": self.cruise_speed_mps,
            }
            | (self._route_summary() if self.legs else {})
        )

    def _route_summary(self) -> dict:
        """A route's legs: each one's length, time (to the next leg's start: its corner), ideal time, cruise
        (None: not judged, too short to reach ``SPEED_FRACTION`` of the asked speed)."""
        v, a = self.speed_mps, self.accel_mps2
        legs = [
            {
                "leg": g.number,
                "of": g.count,
                "length_m": g.length_m,
                "time_s": g.time_s(),
                "ideal_s": None if not v else g.ideal(v, a)[0],
                "cruise_speed_mps": g.cruise_speed_mps() if v and g.judged(v, a) else None,
            }
            for g in self.legs
        ]
        return {"route_ideal_s": self.ideal_s, "legs": legs}

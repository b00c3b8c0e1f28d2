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

The companion judges its own flight with it (the clearance it measures above the map's ground under it,
``VERDICT_BELOW_M``; its along-track progress and speed: ``companion run`` exits 1 and says why);
``tools.metrics`` judges the truth log with it. The reasons are in that order of severity;
:meth:`Verdict.failure` gives the first.
"""

from __future__ import annotations

import math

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


def high_band_m(clearance_m: float) -> float:
    """How far above the asked clearance the vehicle may fly (for at most ``HIGH_MAX_S`` at a stretch)."""
    return max(HIGH_BAND_MIN_M, HIGH_BAND_FRACTION * clearance_m)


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

    @property
    def ideal_s(self) -> float | None:
        """The time the mission flown so far takes a vehicle that leaves at the engagement's speed,
        accelerates at ``accel_mps2`` to the asked speed and holds it (None without both)."""
        if self._first is None or self._last is None or not self.speed_mps or self.accel_mps2 is None:
            return None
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
        if self.speed_mps:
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

    def failure(self) -> str | None:
        """The most severe reason the mission was not flown as asked, None when it was."""
        r = self.reasons()
        return r[0] if r else None

    def summary(self) -> dict:
        tilt = {} if self.tilt_limit_rad is None else {"at_tilt_limit_s": self.at_tilt_limit_s}
        return tilt | {
            "floor_m": self.floor_m,
            "below_floor": self.min_clear is not None and self.min_clear < self.floor_m,
            "high_band_m": self.band_m,
            "longest_high_s": self.high_s,
            "cruise_speed_mps": self.cruise_speed_mps,
        }

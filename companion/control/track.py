"""The cross-track loop of attitude mode: cross-track error ``e`` (m, right of the track) -> roll (rad).

With the yaw on the track (the attitude target carries the track's heading), a roll ``phi`` accelerates the
vehicle across it: ``e'' = g tan(phi) - (k/m) e'`` (drag). PD on ``e`` and its rate,

    phi = -atan((e / T^2 + 2 e' / T) / g),     bounded to +-max_roll,

makes the loop without drag ``e'' + 2 e' / T + e / T^2 = 0``: a double pole at ``-1/T``, so a step in ``e``
decays as ``(1 + t/T) exp(-t/T)``, without overshoot (drag only damps it more; the autopilot's attitude
loop adds a lag, a small overshoot, which the tests bound).

The gains come from the airframe: ``T = 4 / (g speed_kp)`` puts the cross-track poles at a quarter of the
forward speed loop's crossover (``g speed_kp``, tuned to the attitude loop the airframe flies with: the
realistic quad's 0.5 rad per m/s gives 4.9 /s, so T = 0.82 s), never faster than ``MIN_TAU_S`` (the
thesis airframe's B.5 Kp of 9 rad per m/s would give 45 ms, far beyond any autopilot's attitude loop).
The roll is bounded by the airframe's comfort horizontal acceleration, ``atan(max_accel_mps2 / g)``, within
its tilt limit. Alone (no integrator) a steady crosswind ``w`` across the track leaves ``e = (k/m) w T^2``;
the companion flies :class:`CrossTrackI`, this loop with an integrator, on every line and leg.
"""

from __future__ import annotations

import math

MIN_TAU_S = 0.5  # s, the fastest cross-track time constant (the autopilots' attitude loops: ~5 /s)


class CrossTrack:
    """Cross-track error and rate -> roll command (rad, right wing down positive). Stateless."""

    @classmethod
    def for_vehicle(cls, vehicle) -> CrossTrack:
        """The loop of ``vehicle`` (:class:`~companion.control.base.VehicleParams`): see the module doc."""
        g = vehicle.g
        tau = max(MIN_TAU_S, 4.0 / (g * vehicle.speed_kp)) if vehicle.speed_kp > 0 else MIN_TAU_S
        max_roll = min(math.atan(vehicle.max_accel_mps2 / g), vehicle.max_pitch_rad)
        return cls(tau, max_roll, g)

    def __init__(self, tau_s: float, max_roll_rad: float, g: float):
        if not (tau_s > 0 and 0 < max_roll_rad < math.pi / 2 and g > 0):
            got = f"{tau_s}, {max_roll_rad}, {g}"
            raise ValueError(f"CrossTrack: need tau_s > 0, 0 < max_roll_rad < pi/2, g > 0 (got {got})")
        self.tau_s = tau_s
        self.max_roll = max_roll_rad
        self.g = g
        self.kp = 1.0 / (tau_s * tau_s)  # 1/s^2: m/s^2 of lateral acceleration per m
        self.kd = 2.0 / tau_s  # 1/s: m/s^2 per m/s

    def roll(self, e: float, e_rate: float) -> float:
        """Roll (rad) for cross-track error ``e`` (m, right of the line) and its rate (m/s)."""
        phi = -math.atan((self.kp * e + self.kd * e_rate) / self.g)
        return min(max(phi, -self.max_roll), self.max_roll)


class CrossTrackI:
    """The cross-track loop with an integrator (a single line and a mission's legs: a steady crosswind, or a
    steady side force, leaves no offset -- real PX4 SIH at 5 m/s held a +5 deg roll for the whole line and
    still drifted 1.1 m off it under :class:`CrossTrack` alone).

    PID on ``e`` with a triple pole at ``-1/T`` (``T`` as :class:`CrossTrack`'s): ``kp = 3/T^2``,
    ``kd = 3/T``, ``ki = 1/T^3`` (lateral acceleration per m, per m/s, per m s); the integral's acceleration
    is held within the roll limit's (no wind-up), :meth:`reset` at each leg (the crosswind across it
    changes with its heading). Without it the PD leaves ``e = (k/m) w T^2``: 0.94 m in a 7 m/s crosswind for
    the realistic quad, above the issue's 0.5 m."""

    def __init__(self, loop: CrossTrack):
        t = loop.tau_s
        self.loop = loop
        self.kp, self.kd, self.ki = 3.0 / (t * t), 3.0 / t, 1.0 / (t * t * t)
        self.a_max = loop.g * math.tan(loop.max_roll)
        self.reset()

    def reset(self) -> None:
        self._i = 0.0  # m s: the integral of e
        self._t: float | None = None

    def carry(self, old: CrossTrackI) -> None:
        """Continue ``old``'s integral (a new vehicle model in flight; the new clamp from the next cycle)."""
        self._i, self._t = old._i, old._t

    def roll(self, t: float, e: float, e_rate: float) -> float:
        if self._t is not None and 0.0 < t - self._t < 0.5:
            self._i += e * (t - self._t)
            lim = self.a_max / self.ki
            self._i = min(max(self._i, -lim), lim)
        self._t = t
        a = self.kp * e + self.kd * e_rate + self.ki * self._i
        phi = -math.atan(a / self.loop.g)
        return min(max(phi, -self.loop.max_roll), self.loop.max_roll)


__all__ = ["MIN_TAU_S", "CrossTrack", "CrossTrackI"]

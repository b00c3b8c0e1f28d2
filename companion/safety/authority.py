"""Bounded authority: no single attitude target, held for the autopilot's timeout, may hurt the vehicle.

The autopilot flies the last attitude target until the next one arrives or its own timeout ``H``
(ArduPilot GUID_TIMEOUT, PX4 COM_OF_LOSS_T) -- through a stall of the companion, for instance -- and then
stops the vertical motion itself at its own deceleration ``d`` (ArduPilot WPNAV_ACCEL_Z, PX4's hold). So
the thrust the companion commands is bounded every cycle, with the commanded pitch ``theta`` (the
attitude target levels roll), so that the vertical acceleration ``a = T cos(theta) / m - g``

* stays within the airframe's band ``[-max_accel_down, +max_accel_up]`` around hover (:func:`thrust_bounds`);
* held for ``H`` from the vehicle's vertical speed ``vz`` now and then stopped at ``d``, loses at most the
  clearance margin below (the clearance above the highest known ground the vehicle can reach in that
  time, minus the floor ``min_clearance_m``) and gains at most the margin to the ceiling
  (:func:`held_loss`, :func:`held_accel_floor`);
* ramps from hover to that band over ``HANDOVER_S`` after every engagement, so the first targets after a
  take-off (the vehicle still climbing) or a stale hold are near hover.

:func:`hold_check` refuses, before engaging, an autopilot that would hold a target forever or long enough
to build more than ``safe_hold_vz_mps`` of vertical speed inside the band.
"""

from __future__ import annotations

import dataclasses
import math

from companion.messages import Command

DEFAULT_HOLD_S = 3.0  # s: ArduPilot's GUID_TIMEOUT default, assumed until the autopilot's own is read
HANDOVER_S = 1.0  # s: after an engagement the band ramps from 0 (hover) to its full width


def thrust_bounds(
    mass_kg: float, g: float, pitch: float, up_mps2: float, down_mps2: float
) -> tuple[float, float]:
    """(min, max) thrust in N keeping the vertical acceleration within ``[-down, +up]`` at ``pitch``
    (signed: a negative ``down`` is a floor above hover, a negative ``up`` a ceiling below it)."""
    c = max(math.cos(pitch), 0.1)
    return mass_kg * max(g - down_mps2, 0.0) / c, mass_kg * max(g + up_mps2, 0.0) / c


def bound_thrust(cmd: Command, mass_kg: float, g: float, up_mps2: float, down_mps2: float) -> Command:
    """``cmd`` with its thrust clamped to :func:`thrust_bounds` (attitude commands only)."""
    if cmd.thrust_n is None or cmd.pitch is None:
        return cmd
    lo, hi = thrust_bounds(mass_kg, g, float(cmd.pitch), up_mps2, down_mps2)
    thrust = min(max(float(cmd.thrust_n), lo), hi)
    return cmd if thrust == cmd.thrust_n else dataclasses.replace(cmd, thrust_n=thrust)


def held_loss(vz: float, accel: float, hold_s: float, decel: float) -> float:
    """Height (m, >= 0) lost below the altitude now by a target of vertical acceleration ``accel`` (m/s^2,
    up positive) held ``hold_s`` from the vertical speed ``vz`` (m/s, up), the autopilot then stopping a
    descent at ``decel`` (m/s^2)."""
    v1 = vz + accel * hold_s
    if v1 < 0.0:  # still descending when the autopilot takes over: the lowest point is after its stop
        return max(0.0, -(vz * hold_s + 0.5 * accel * hold_s**2) + v1 * v1 / (2.0 * decel))
    if vz < 0.0:  # the held target itself arrests the descent, at t = -vz / accel <= hold_s
        return vz * vz / (2.0 * accel)
    return 0.0


def held_accel_floor(vz: float, margin_m: float, hold_s: float, decel: float) -> float:
    """The lowest vertical acceleration (m/s^2) a target held ``hold_s`` from ``vz`` may command so that
    :func:`held_loss` <= ``margin_m``; ``inf`` when none can (already below the floor, or at it and still
    descending). The exact inverse of :func:`held_loss`, which decreases with ``accel``."""
    if margin_m < 0.0 or (margin_m == 0.0 and vz < 0.0):
        return math.inf
    h, d = hold_s, decel
    if vz < 0.0 and margin_m < -vz * h / 2.0:  # only a target that stops the descent itself within h
        return vz * vz / (2.0 * margin_m)
    # still descending at h (v1 < 0): -(vz h + a h^2/2) + (vz + a h)^2 / (2 d) = margin, the smaller root
    qa = h * h / (2.0 * d)
    qb = vz * h / d - h * h / 2.0
    qc = vz * vz / (2.0 * d) - vz * h - margin_m
    return (-qb - math.sqrt(max(qb * qb - 4.0 * qa * qc, 0.0))) / (2.0 * qa)


def held_band(
    vz: float,
    below_m: float,
    above_m: float,
    hold_s: float,
    decel: float,
    up: float,
    down: float,
    ramp: float = 1.0,
) -> tuple[float, float]:
    """(up, down) m/s^2 for :func:`bound_thrust`: the band ``[-down, +up]`` narrowed so that a target held
    ``hold_s`` from ``vz`` loses at most ``below_m`` and gains at most ``above_m`` (where both cannot hold
    -- below the floor and the ceiling at once -- the ground wins), then to ``ramp`` x the band around
    hover (the hand-over) as far as that safe set allows: a target that must stop a descent still does."""
    lo = max(-down, held_accel_floor(vz, below_m, hold_s, decel))
    hi = min(up, -held_accel_floor(-vz, above_m, hold_s, decel))
    if lo > hi:
        lo = hi = min(lo, up)
    r_lo, r_hi = max(lo, -ramp * down), min(hi, ramp * up)
    if r_lo > r_hi:  # the ramp's band is outside the safe set: its point nearest hover
        r_lo = r_hi = min(max(0.0, lo), hi)
    return r_hi, -r_lo


def narrowed_band(band: tuple[float, float], safe_vz_mps: float, hold_s: float) -> tuple[float, float]:
    """``band`` (up, down m/s^2) narrowed so that a target held ``hold_s`` builds at most ``safe_vz_mps``
    (just inside :func:`hold_check`'s limit); unchanged when it already does."""
    a = safe_vz_mps / hold_s * (1.0 - 1e-9)
    return band if max(band) <= a else (min(band[0], a), min(band[1], a))


def level_band(safety, clearance_m: float, hold_s: float, band: tuple[float, float]) -> tuple[float, float]:
    """(up, down) m/s^2: ``band`` as far as a target held ``hold_s`` in level flight at ``clearance_m``
    allows (``safety`` a ``SafetyConfig``: its floor, ceiling and ``hold_decel_mps2``) -- what the
    controller and the planner plan within (:func:`held_band` bounds each cycle)."""
    below, above = clearance_m - safety.min_clearance_m, safety.ceiling_m - clearance_m
    return held_band(0.0, below, above, hold_s, safety.hold_decel_mps2, *band)


def hold_check(
    hold_s: float | None, name: str, up_mps2: float, down_mps2: float, safe_vz_mps: float
) -> str | None:
    """Why attitude mode must not engage with an autopilot that holds a target ``hold_s`` (None = fine).

    ``hold_s`` <= 0 or None means the autopilot holds a target forever."""
    a = max(up_mps2, down_mps2)
    safe_s = safe_vz_mps / a
    if hold_s is None or not math.isfinite(hold_s) or hold_s <= 0:
        return (
            f"{name} = {hold_s}: the autopilot would fly a held attitude target forever; "
            f"set {name} to at most {safe_s:.1f} s"
        )
    if a * hold_s > safe_vz_mps:
        return (
            f"{name} = {hold_s:g} s: a held attitude target could build {a * hold_s:.1f} m/s of vertical "
            f"speed (limit {safe_vz_mps:g} m/s at {a:g} m/s^2); set {name} to at most {safe_s:.1f} s"
        )
    return None


__all__ = [
    "DEFAULT_HOLD_S",
    "HANDOVER_S",
    "bound_thrust",
    "held_accel_floor",
    "held_band",
    "held_loss",
    "hold_check",
    "level_band",
    "narrowed_band",
    "thrust_bounds",
]

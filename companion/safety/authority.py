"""Bounded authority: no single attitude target can fly the vehicle away.

The autopilot flies the last attitude target until the next one arrives or its own timeout
(ArduPilot GUID_TIMEOUT, PX4 COM_OF_LOSS_T) -- through a stall of the companion, for instance. So
the thrust the companion commands is kept around hover: with the commanded pitch ``theta`` (the
attitude target levels roll), the vertical acceleration ``T cos(theta) / m - g`` stays within
``[-max_accel_down, +max_accel_up]``. Held for the autopilot's timeout ``H``, a target then builds at
most ``max_accel * H`` of vertical speed, which :func:`hold_check` compares with the airframe's
``safe_hold_vz_mps`` before engaging.
"""

from __future__ import annotations

import dataclasses
import math

from companion.messages import Command


def thrust_bounds(
    mass_kg: float, g: float, pitch: float, up_mps2: float, down_mps2: float
) -> tuple[float, float]:
    """(min, max) thrust in N keeping the vertical acceleration within ``[-down, +up]`` at ``pitch``."""
    c = max(math.cos(pitch), 0.1)
    return mass_kg * max(g - down_mps2, 0.0) / c, mass_kg * (g + up_mps2) / c


def bound_thrust(cmd: Command, mass_kg: float, g: float, up_mps2: float, down_mps2: float) -> Command:
    """``cmd`` with its thrust clamped to :func:`thrust_bounds` (attitude commands only)."""
    if cmd.thrust_n is None or cmd.pitch is None:
        return cmd
    lo, hi = thrust_bounds(mass_kg, g, float(cmd.pitch), up_mps2, down_mps2)
    thrust = min(max(float(cmd.thrust_n), lo), hi)
    return cmd if thrust == cmd.thrust_n else dataclasses.replace(cmd, thrust_n=thrust)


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


__all__ = ["bound_thrust", "hold_check", "thrust_bounds"]

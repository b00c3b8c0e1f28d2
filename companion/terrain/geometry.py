"""Beam geometry: body beam -> world direction -> terrain hit (attitude-compensated).

The rotation body -> LOCAL_NED is MAVLink ATTITUDE's ZYX Euler sequence,
R = Rz(yaw) @ Ry(pitch) @ Rx(roll). A beam tilted ``a`` toward the nose, (sin a, 0, cos a) FRD, at
pitch ``theta`` (nose up positive) and zero roll points at (sin(a+theta), 0, cos(a+theta)) NED:
nose down shortens the look-ahead. The thesis ignores attitude; we do not.
"""

from __future__ import annotations

import math

from companion.messages import Attitude, Position


def rotation_body_to_ned(roll: float, pitch: float, yaw: float) -> tuple[tuple[float, float, float], ...]:
    """3x3 rotation matrix (rows) taking FRD body vectors to NED."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (
        (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        (-sp, cp * sr, cp * cr),
    )


def beam_world(att: Attitude, beam_body) -> tuple[float, float, float]:
    """Unit beam direction (n, e, d) in LOCAL_NED for body beam ``beam_body`` (FRD) at attitude ``att``."""
    # rotation_body_to_ned(...) @ beam_body, written out: this runs once per range sample
    roll, pitch, yaw = att.roll, att.pitch, att.yaw
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    bx, by, bz = beam_body
    v0 = cy * cp * bx + (cy * sp * sr - sy * cr) * by + (cy * sp * cr + sy * sr) * bz
    v1 = sy * cp * bx + (sy * sp * sr + cy * cr) * by + (sy * sp * cr - cy * sr) * bz
    v2 = -sp * bx + cp * sr * by + cp * cr * bz
    m = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    return (v0 / m, v1 / m, v2 / m)


def beam_hit(pos: Position, att: Attitude, distance_m: float, beam_body) -> tuple[float, float]:
    """Terrain point hit by the beam: ``(s, h)`` = (along-track x of the hit, m; height -z of the hit, m)."""
    n, _e, d = beam_world(att, beam_body)
    return (pos.x + distance_m * n, -(pos.z + distance_m * d))


def beam_height_variance(att: Attitude, beam_body, range_variance: float) -> float:
    """Variance (m^2) of the hit height from the range variance: dh = -d * dr."""
    d = beam_world(att, beam_body)[2]
    return d * d * range_variance

"""SI -> MAVLink: the one place the companion converts outbound units and frames.

Pure functions: they build pymavlink message objects and never touch a connection.
Flavor rules (what the autopilots do, observed on ArduCopter 4.7 and PX4 1.17 SITLs):

* SET_POSITION_TARGET_LOCAL_NED, both flavors: position + velocity + yaw (``0x09C0``), frame LOCAL_NED, the
  targets given in the track frame (:mod:`companion.track`: the along-track carrot, the cross-track line,
  the speed along the track) and turned into LOCAL_NED here; yaw = the track's heading, so the beam looks
  along the track. ArduPilot Copter ignores whole groups (any of x/y/z ignored means the position is
  ignored). PX4 takes each field alone (MavlinkReceiver::handle_message_set_position_target_local_ned: an
  ignored field becomes NaN in the trajectory_setpoint, the position controller adds the velocity as
  feed-forward to its position loop) but refuses a setpoint ("invalid setpoints", "Failsafe: stop and
  wait") unless every axis has a position, velocity or acceleration and x/y come in pairs (0x0DD3, z + vx +
  vz, leaves y without a setpoint and the vehicle does not move). The former PX4 mask, z + vx + vy + vz
  (0x0DC3), held no position across the track: the vehicle drifted 3.6-5.1 m off it.
* SET_ATTITUDE_TARGET: quaternion from (roll, pitch, yaw) with yaw the track's heading (not the vehicle's
  current yaw) and roll the cross-track controller's, thrust normalised by the maximum thrust, body rates
  ignored (type_mask 7). ArduPilot reads thrust as a climb rate unless GUID_OPTIONS bit 3 is set (the link
  verifies it before attitude mode engages).
"""

from __future__ import annotations

import functools
import math
import os
from enum import StrEnum

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from companion.track import NORTH, TrackFrame  # noqa: E402

mavlink = mavutil.mavlink


class Flavor(StrEnum):
    ARDUPILOT = "ardupilot"
    PX4 = "px4"
    GENERIC = "generic"  # some other autopilot: standard per-axis MAVLink semantics


def flavor_of(autopilot: int) -> Flavor:
    """Flavor from HEARTBEAT.autopilot (3 ARDUPILOTMEGA, 12 PX4)."""
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return Flavor.ARDUPILOT
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return Flavor.PX4
    return Flavor.GENERIC


# type_mask bits: set = ignore.
MASK_POS_VEL_YAW = 0x09C0  # x y z + vx vy vz + yaw; accel and yaw rate ignored (every flavor)
ATT_MASK_IGNORE_RATES = 0x07  # roll/pitch/yaw body rates ignored; attitude and thrust used
FRAME_LOCAL_NED = mavlink.MAV_FRAME_LOCAL_NED
GUID_OPTIONS_THRUST_BIT = 8  # GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET thrust is thrust, not climb rate

# Flight modes by flavor. ArduCopter: custom_mode = mode number. PX4: (main, sub), shown in the
# heartbeat as main << 16 | sub << 24.
ARDUPILOT_MODES = {
    "STABILIZE": 0,
    "ALT_HOLD": 2,
    "AUTO": 3,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "LAND": 9,
    "BRAKE": 17,
    "GUIDED_NOGPS": 20,
}
PX4_MODES = {
    "MANUAL": (1, 0),
    "ALTCTL": (2, 0),
    "POSCTL": (3, 0),
    "AUTO.LOITER": (4, 3),
    "AUTO.TAKEOFF": (4, 2),
    "AUTO.RTL": (4, 5),
    "AUTO.LAND": (4, 6),
    "AUTO.MISSION": (4, 4),
    "ACRO": (5, 0),
    "OFFBOARD": (6, 0),
}
# What the companion's generic intents mean on each flavor.
INTENT_MODES = {
    Flavor.ARDUPILOT: {"offboard": "GUIDED", "hold": "LOITER", "land": "LAND"},
    Flavor.PX4: {"offboard": "OFFBOARD", "hold": "AUTO.LOITER", "land": "AUTO.LAND"},
    Flavor.GENERIC: {"offboard": "OFFBOARD", "hold": "AUTO.LOITER", "land": "AUTO.LAND"},
}


@functools.lru_cache(maxsize=256)  # a pure lookup, asked several times per message (6 % of a flight)
def mode_name(flavor: Flavor, custom_mode: int) -> str:
    """Human name of a heartbeat's custom_mode (``"MODE(1234)"`` when unknown)."""
    if flavor is Flavor.ARDUPILOT:
        for name, num in ARDUPILOT_MODES.items():
            if num == custom_mode:
                return name
    else:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        for name, (m, s) in PX4_MODES.items():
            if m == main and (s == sub or (s == 0 and main != 4)):
                return name
    return f"MODE({custom_mode})"


def mode_params(flavor: Flavor, name: str) -> tuple[float, float, float]:
    """DO_SET_MODE params 1-3 for a mode name. Raises KeyError naming the mode."""
    if flavor is Flavor.ARDUPILOT:
        if name not in ARDUPILOT_MODES:
            raise KeyError(f"ArduPilot has no mode {name!r}")
        return 1.0, float(ARDUPILOT_MODES[name]), 0.0
    if name not in PX4_MODES:
        raise KeyError(f"PX4 has no mode {name!r}")
    main, sub = PX4_MODES[name]
    return 1.0, float(main), float(sub)


def mode_matches(flavor: Flavor, custom_mode: int, name: str) -> bool:
    """Whether a heartbeat's custom_mode is the mode ``name``."""
    if flavor is Flavor.ARDUPILOT:
        return custom_mode == ARDUPILOT_MODES.get(name, -1)
    main, sub = PX4_MODES.get(name, (-1, -1))
    hb_main, hb_sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    return hb_main == main and (sub == 0 or hb_sub == sub)


def result_name(result: int) -> str:
    """MAV_RESULT name without its prefix (``ACCEPTED``, ``TEMPORARILY_REJECTED``, ...)."""
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name.removeprefix("MAV_RESULT_") if entry else f"RESULT_{result}"


def command_name(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry else f"CMD_{command}"


def time_ms(t: float) -> int:
    """Autopilot time (s) -> time_boot_ms (uint32)."""
    return int(round(t * 1000.0)) & 0xFFFFFFFF


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of the ZYX (yaw, pitch, roll) rotation body -> NED, as MAVLink's ATTITUDE angles."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def position_target(
    t: float,
    target_system: int,
    target_component: int,
    alt: float,
    climb: float,
    speed: float,
    along: float,
    cross: float = 0.0,
    track: TrackFrame = NORTH,
    yaw: float | None = None,
):
    """SET_POSITION_TARGET_LOCAL_NED for altitude ``alt`` (m up), climb (m/s up), ``speed`` along the track
    (m/s), at the along-track carrot ``along`` (m) on the line ``cross`` (m) of ``track``; yaw = its
    heading, or ``yaw`` (rad from north: a route's next leg, turning before the corner). Every flavor gets
    the same (see the module docstring)."""
    x, y = track.point_to_ned(along, cross)
    vx, vy = track.to_ned(speed, 0.0)
    return mavlink.MAVLink_set_position_target_local_ned_message(
        time_ms(t),
        target_system,
        target_component,
        FRAME_LOCAL_NED,
        MASK_POS_VEL_YAW,
        x,
        y,
        -alt,
        vx,
        vy,
        -climb,
        0.0,
        0.0,
        0.0,
        track.heading_rad if yaw is None else yaw,
        0.0,
    )


def throttle(thrust_n: float, thrust_max_n: float, tilt: float, vertical: bool, clamp: bool = True) -> float:
    """The normalised SET_ATTITUDE_TARGET thrust for a body thrust ``thrust_n`` at ``tilt`` (rad from level).

    ``vertical``: the autopilot reads the thrust as the vertical component and boosts it by 1/cos(tilt) itself
    (ArduCopter with ATC_ANGLE_BOOST 1), so the companion sends ``thrust_n cos(tilt)``; otherwise (PX4, whose
    offboard attitude thrust is the body z thrust) the body thrust as it is. ``clamp=False`` (the thesis's
    unconstrained comparison, ``thrust_limits = false``) sends it outside [0, 1]: real autopilots clamp it,
    the SITL's ``--no-thrust-limits`` does not."""
    if thrust_max_n <= 0:
        raise ValueError(f"thrust_max_n must be > 0 (got {thrust_max_n})")
    thrust = thrust_n / thrust_max_n
    if vertical:
        thrust *= max(math.cos(tilt), 0.1)
    return min(max(thrust, 0.0), 1.0) if clamp else thrust


def attitude_target(
    t: float,
    target_system: int,
    target_component: int,
    pitch: float,
    thrust_n: float,
    thrust_max_n: float,
    yaw: float = 0.0,
    clamp: bool = True,
    vertical: bool = False,
    roll: float = 0.0,
):
    """SET_ATTITUDE_TARGET: ``roll`` (rad, right down), ``pitch`` (rad, nose up), ``yaw`` (rad, LOCAL_NED);
    thrust normalised by :func:`throttle` at the tilt of that attitude (``vertical``: the autopilot boosts
    it by 1/cos(tilt) itself)."""
    tilt = math.acos(max(-1.0, min(1.0, math.cos(pitch) * math.cos(roll))))
    thrust = throttle(thrust_n, thrust_max_n, tilt, vertical, clamp)
    q = quaternion_from_euler(roll, pitch, yaw)
    return mavlink.MAVLink_set_attitude_target_message(
        time_ms(t), target_system, target_component, ATT_MASK_IGNORE_RATES, list(q), 0.0, 0.0, 0.0, thrust
    )


def statustext_chunks(text: str, limit: int = 50) -> list[bytes]:
    """Split ``text`` into <= ``limit``-byte ASCII chunks (STATUSTEXT holds 50 characters)."""
    raw = text.encode("ascii", "replace")
    return [raw[i : i + limit] for i in range(0, max(len(raw), 1), limit)]

"""What makes the emulator an ArduPilot Copter or a PX4 multicopter: identities, modes, parameters, rules.

No MAVLink objects here (the protocol's enum numbers are data); ``sitl.autopilot.codec`` does the encoding
and ``sitl.autopilot.core`` the state machine that consults these rules. Behaviour follows MAVLINK.md §2-§4,
§8 (ArduCopter 4.7 SITL) and §9 (PX4 1.17 SITL).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

# MAV_RESULT
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED, IN_PROGRESS = 0, 1, 2, 3, 4, 5
# MAV_STATE
STANDBY, ACTIVE, CRITICAL = 3, 4, 5
# MAV_MODE_FLAG
CUSTOM_MODE_ENABLED, AUTO_ENABLED, GUIDED_ENABLED, STABILIZE_ENABLED, MANUAL_INPUT_ENABLED, SAFETY_ARMED = (
    1,
    4,
    8,
    16,
    64,
    128,
)
# MAV_PARAM_TYPE
INT8, INT32, REAL32 = 2, 6, 9
FORCE_MAGIC = 21196  # ARM_DISARM param2: skip the checks


@dataclass(frozen=True, slots=True)
class Mode:
    name: str  # as the ground stations name it (ArduPilot "GUIDED", PX4 "OFFBOARD", "AUTO.RTL")
    custom_mode: int  # HEARTBEAT.custom_mode
    kind: str  # behaviour: stabilize | althold | guided | offboard | hold | takeoff | rtl | land
    needs_position: bool = True  # refused before the position estimate is ready
    armable: bool = True  # arming allowed in this mode


@dataclass(frozen=True, slots=True)
class Param:
    value: float
    ptype: int  # MAV_PARAM_TYPE


@dataclass(frozen=True)
class Flavor:
    name: str
    autopilot: int  # MAV_AUTOPILOT: 3 ARDUPILOTMEGA, 12 PX4
    modes: tuple[Mode, ...]
    boot_mode: str
    params: dict[str, Param] = field(default_factory=dict)
    flight_sw_version: int = 0
    takeoff_speed_mps: float = 2.5  # m/s, climb rate of a commanded take-off
    max_climb_mps: float = 2.5  # m/s
    max_descent_mps: float = 1.5  # m/s
    accel_z_mps2: float = 2.5  # m/s^2, braking of a position target (WPNAV_ACCEL_Z, MPC_ACC_DOWN_MAX)
    land_speed_mps: float = 1.0  # m/s (the brief's emulator choice)
    return_speed_mps: float = 5.0  # m/s, RTL horizontal speed
    max_speed_mps: float = 20.0  # m/s, horizontal velocity command limit
    pos_p: float = 1.0  # 1/s, position error -> velocity (ArduPilot PSC_POSXY_P, PX4 MPC_XY_P)

    def mode(self, name: str) -> Mode:
        for m in self.modes:
            if m.name == name:
                return m
        raise KeyError(name)

    def mode_by_number(self, custom_mode: int) -> Mode | None:
        for m in self.modes:
            if m.custom_mode == custom_mode:
                return m
        return None

    @property
    def is_px4(self) -> bool:
        return self.autopilot == 12

    def base_mode(self, mode: Mode, armed: bool) -> int:
        bm = CUSTOM_MODE_ENABLED | (SAFETY_ARMED if armed else 0)
        if self.is_px4:
            # PX4 MavlinkStreamHeartbeat from vehicle_control_mode (commander ModeUtil/control_mode.cpp):
            # MANUAL/ALTCTL/POSCTL have manual + attitude control -> MANUAL_INPUT | STABILIZE; the AUTO.*
            # modes have auto control -> AUTO | STABILIZE | GUIDED; OFFBOARD (position, velocity or
            # attitude setpoints) only attitude control -> STABILIZE, neither AUTO nor GUIDED.
            if mode.kind in ("stabilize", "althold") or mode.name == "POSCTL":
                bm |= MANUAL_INPUT_ENABLED | STABILIZE_ENABLED
            elif mode.kind == "offboard":
                bm |= STABILIZE_ENABLED
            else:
                bm |= AUTO_ENABLED | STABILIZE_ENABLED | GUIDED_ENABLED
            return bm
        # ArduCopter GCS_MAVLINK_Copter::base_mode(): always STABILIZE | MANUAL_INPUT, GUIDED in nav modes.
        bm |= STABILIZE_ENABLED | MANUAL_INPUT_ENABLED
        if mode.name in ("AUTO", "GUIDED", "LOITER", "RTL", "CIRCLE", "POSHOLD", "BRAKE", "SMART_RTL"):
            bm |= GUIDED_ENABLED
        return bm

    def param_value(self, params: dict[str, float], name: str, default: float) -> float:
        v = params.get(name)
        return default if v is None or not math.isfinite(v) else v


def px4_mode(main: int, sub: int = 0) -> int:
    """PX4 custom_mode: main mode in byte 2, sub mode in byte 3."""
    return (main << 16) | (sub << 24)


ARDUPILOT = Flavor(
    name="ardupilot",
    autopilot=3,
    modes=(
        Mode("STABILIZE", 0, "stabilize", needs_position=False),
        Mode("ALT_HOLD", 2, "althold", needs_position=False),
        Mode("GUIDED", 4, "guided"),
        Mode("LOITER", 5, "hold"),
        Mode("RTL", 6, "rtl", armable=False),
        Mode("LAND", 9, "land", needs_position=False, armable=False),
        Mode("BRAKE", 17, "hold", armable=False),
    ),
    boot_mode="STABILIZE",
    params={
        "GUID_OPTIONS": Param(0, INT32),
        "GUID_TIMEOUT": Param(3.0, REAL32),  # s
        "DISARM_DELAY": Param(10, INT8),  # s
        "RNGFND1_TYPE": Param(10, INT8),  # MAVLink
        "RNGFND1_ORIENT": Param(25, INT8),  # replaced by the configured orientation at start
        "RNGFND1_MIN": Param(0.2, REAL32),  # m (4.7: metres)
        "RNGFND1_MAX": Param(70.0, REAL32),  # m
        "RTL_ALT": Param(1500, INT32),  # cm
        "WPNAV_SPEED_UP": Param(250, REAL32),  # cm/s
        "PILOT_SPEED_UP": Param(250, INT32),  # cm/s
        "PILOT_SPEED_DN": Param(150, INT32),  # cm/s
        "ANGLE_MAX": Param(4500, INT32),  # cdeg, replaced by the preset's tilt limit
        "MOT_THST_HOVER": Param(0.35, REAL32),  # 0..1, replaced by the preset's hover throttle
        "SYSID_THISMAV": Param(1, INT32),
    },
    flight_sw_version=(4 << 24) | (7 << 16) | (0 << 8) | 0,
    takeoff_speed_mps=2.5,
    max_climb_mps=2.5,
    max_descent_mps=1.5,
    accel_z_mps2=2.5,  # WPNAV_ACCEL_Z 250 cm/s^2
    return_speed_mps=10.0,
)

PX4 = Flavor(
    name="px4",
    autopilot=12,
    modes=(
        Mode("MANUAL", px4_mode(1), "stabilize", needs_position=False),
        Mode("ALTCTL", px4_mode(2), "althold", needs_position=False),
        Mode("POSCTL", px4_mode(3), "hold"),
        Mode("AUTO.TAKEOFF", px4_mode(4, 2), "takeoff"),
        Mode("AUTO.LOITER", px4_mode(4, 3), "hold"),
        Mode("AUTO.RTL", px4_mode(4, 5), "rtl"),
        Mode("AUTO.LAND", px4_mode(4, 6), "land", needs_position=False),
        Mode("OFFBOARD", px4_mode(6), "offboard"),
    ),
    boot_mode="POSCTL",
    params={
        "COM_OF_LOSS_T": Param(1.0, REAL32),  # s
        "COM_OBL_RC_ACT": Param(
            0, INT32
        ),  # 0 position (no RC here -> Return), 1 alt, 2 manual, 3 RTL, 4 land, 5 hold
        "MIS_TAKEOFF_ALT": Param(2.5, REAL32),  # m
        "COM_DISARM_PRFLT": Param(10.0, REAL32),  # s
        "COM_DISARM_LAND": Param(2.0, REAL32),  # s
        "MPC_TKO_SPEED": Param(1.5, REAL32),  # m/s
        "RTL_RETURN_ALT": Param(60.0, REAL32),  # m
        "MPC_THR_HOVER": Param(0.5, REAL32),  # 0..1, replaced by the preset's hover throttle
        "MPC_TILTMAX_AIR": Param(45.0, REAL32),  # deg, replaced by the preset's tilt limit
        "MPC_Z_VEL_MAX_UP": Param(3.0, REAL32),  # m/s (= max_climb_mps below)
        "MPC_Z_VEL_MAX_DN": Param(1.0, REAL32),  # m/s (= max_descent_mps below)
        "MAV_SYS_ID": Param(1, INT32),
    },
    flight_sw_version=(1 << 24) | (17 << 16) | (0 << 8) | 0,
    takeoff_speed_mps=1.5,
    max_climb_mps=3.0,  # MPC_Z_VEL_MAX_UP
    max_descent_mps=1.0,  # MPC_Z_VEL_MAX_DN
    accel_z_mps2=3.0,  # MPC_ACC_DOWN_MAX
    return_speed_mps=5.0,
)

FLAVORS = {"ardupilot": ARDUPILOT, "px4": PX4}


# --- SET_POSITION_TARGET_LOCAL_NED interpretation ---
# type_mask bits (set = ignore)
_X, _Y, _Z, _VX, _VY, _VZ, _AX, _AY, _AZ = 1, 2, 4, 8, 16, 32, 64, 128, 256
_FORCE = 512


@dataclass(frozen=True, slots=True)
class AxisTarget:
    """What the autopilot will track, per axis, after the flavor's rules. None = not commanded."""

    x: float | None  # m, along-track position target
    vx: float | None  # m/s, forward velocity (feed-forward when x is set)
    alt: float | None  # m, altitude target
    vz_up: float | None  # m/s, climb (feed-forward when alt is set)
    kind: str  # "posvel" | "pos" | "vel" | "accel" | "stop" (ArduPilot) / "axes" (PX4)


def interpret_position_target(
    flavor: Flavor, type_mask: int, x: float, vx: float, alt: float, vz_up: float
) -> AxisTarget:
    """ArduPilot ignores whole groups (any position bit set => no position); PX4 takes each axis alone."""
    if flavor.is_px4:
        return AxisTarget(
            x=None if type_mask & _X else x,
            vx=None if type_mask & _VX else vx,
            alt=None if type_mask & _Z else alt,
            vz_up=None if type_mask & _VZ else vz_up,
            kind="axes",
        )
    # GCS_MAVLINK_Copter::handle_message_set_position_target_local_ned(): force setpoints, non-finite
    # velocities (sane_vel_or_acc_vector) and "position + acceleration without velocity" are not valid:
    # the vehicle stops (mode_guided.init).
    pos_ignore = bool(type_mask & (_X | _Y | _Z))
    vel_ignore = bool(type_mask & (_VX | _VY | _VZ))
    acc_ignore = bool(type_mask & (_AX | _AY | _AZ))
    stop = AxisTarget(None, None, None, None, "stop")
    if type_mask & _FORCE and not acc_ignore:
        return stop
    if not vel_ignore and not (math.isfinite(vx) and math.isfinite(vz_up)):
        return stop
    if not pos_ignore and not vel_ignore:
        return AxisTarget(x, vx, alt, vz_up, "posvel")
    if pos_ignore and not vel_ignore:
        return AxisTarget(None, vx, None, vz_up, "vel")
    if pos_ignore and not acc_ignore:
        return AxisTarget(None, None, None, None, "accel")  # tracked as a stop here (no accel controller)
    if not pos_ignore and acc_ignore:
        return AxisTarget(x, None, alt, None, "pos")
    return stop


def ardupilot_climb_rate(thrust: float, max_climb: float, max_descent: float) -> float:
    """ArduPilot GUIDED attitude target, GUID_OPTIONS bit 3 clear: thrust 0.5 hold, 1 climb, 0 descend."""
    t = min(max(thrust, 0.0), 1.0)
    if t >= 0.5:
        return (t - 0.5) * 2.0 * max_climb
    return (t - 0.5) * 2.0 * max_descent

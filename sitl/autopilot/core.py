"""The emulated autopilot: arming, modes, take-off/land/RTL, setpoint handling, timeouts and failsafes.

SI in, SI out: ``sitl.autopilot.codec`` turns MAVLink into the ``handle_*`` calls here and turns the
``outbox`` (acks, texts, parameter values, requested messages) back into MAVLink. ``update()`` runs at the
physics rate and returns the wrench (thrust [N], roll/pitch/yaw torques [N m]) from the inner loops of
``sitl.autopilot.control``. The flavor (``sitl.autopilot.flavors``) decides what is accepted and how.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from sitl.autopilot import flavors as fl
from sitl.autopilot.control import AltitudeController, AttitudeController, RateDamper, VelocityController
from sitl.autopilot.flavors import AxisTarget, Flavor
from sitl.autopilot.streams import StreamSchedule

log = logging.getLogger(__name__)

# MAV_CMD
CMD_NAV_TAKEOFF, CMD_NAV_LAND, CMD_NAV_RTL = 22, 21, 20
CMD_DO_SET_MODE, CMD_ARM_DISARM, CMD_GET_HOME_POSITION = 176, 400, 410
CMD_SET_MESSAGE_INTERVAL, CMD_REQUEST_MESSAGE, CMD_REQUEST_AUTOPILOT_CAPABILITIES = 511, 512, 520
CMD_GET_MESSAGE_INTERVAL = 510
# MAV_SEVERITY
SEV_CRITICAL, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 4, 5, 6
# MAV_LANDED_STATE
ON_GROUND, IN_AIR, TAKEOFF, LANDING = 1, 2, 3, 4

PX4_STREAM_GAP_S = 0.5  # s, a gap longer than this restarts PX4's "setpoints are streaming" clock
PX4_OFFBOARD_AIR_S = 0.3  # s of stream before OFFBOARD is available in the air (MAVLINK.md §9)
ALT_SYNC_M = 0.01  # m, a position target this close to the reference's own prediction is tracked as sent
PX4_OFFBOARD_ARM_S = 1.0  # s of stream before arming in OFFBOARD is allowed (MAVLINK.md §9)


@dataclass(frozen=True, slots=True)
class Ack:
    command: int
    result: int
    target_system: int
    target_component: int


@dataclass(frozen=True, slots=True)
class Text:
    severity: int
    text: str


@dataclass(frozen=True, slots=True)
class ParamOut:
    name: str
    value: float
    ptype: int
    index: int
    count: int


@dataclass(frozen=True, slots=True)
class SendMessage:
    msg_id: int  # send this message once now (REQUEST_MESSAGE)


@dataclass(frozen=True, slots=True)
class TimesyncOut:
    tc1: int
    ts1: int


@dataclass(frozen=True, slots=True)
class MessageInterval:
    msg_id: int
    interval_us: int


@dataclass
class AutopilotConfig:
    sysid: int = 1
    ekf_delay_s: float = 1.0  # s after boot before the position estimate is "good"
    home_alt_m: float = 0.0  # m, ground altitude at the start point (LOCAL_NED)
    rangefinder_min_m: float = 0.2
    rangefinder_max_m: float = 70.0
    rangefinder_orient: int = 100  # MAV_SENSOR_ORIENTATION reported
    rangefinder_rate_hz: float = 100.0
    period_s: float = 0.01
    # Research option (thesis "without input constraints"): SET_ATTITUDE_TARGET thrust is not clamped to
    # 0..1 before scaling by the maximum thrust (MAVLink's float carries any value). Real autopilots clamp.
    attitude_thrust_clamp: bool = True


def sqrt_controller(error: float, p: float, accel: float) -> float:
    """ArduPilot's AC_PosControl sqrt controller: P near the target, constant deceleration far from it."""
    linear = accel / (p * p)
    if abs(error) <= linear:
        return p * error
    return math.copysign(math.sqrt(2.0 * accel * (abs(error) - 0.5 * linear)), error)


class Autopilot:
    """One emulated vehicle's flight stack. ``t`` is simulated time [s]."""

    def __init__(self, flavor: Flavor, preset, cfg: AutopilotConfig):
        self.flavor, self.preset, self.cfg = flavor, preset, cfg
        self.params: dict[str, float] = {k: float(p.value) for k, p in flavor.params.items()}
        # the hover throttle (SET_ATTITUDE_TARGET thrust x thrust_max_n = m g) and tilt limit of the preset
        hover = preset.mass_kg * preset.g / preset.thrust_max_n
        if flavor.is_px4:
            self.params["MAV_SYS_ID"] = cfg.sysid
            self.params["MPC_THR_HOVER"] = hover
            self.params["MPC_TILTMAX_AIR"] = math.degrees(preset.tilt_max_rad)
        else:
            self.params["MOT_THST_HOVER"] = hover
            self.params["SYSID_THISMAV"] = cfg.sysid
            self.params["RNGFND1_ORIENT"] = cfg.rangefinder_orient
            self.params["RNGFND1_MIN"] = cfg.rangefinder_min_m
            self.params["RNGFND1_MAX"] = cfg.rangefinder_max_m
            self.params["ANGLE_MAX"] = round(math.degrees(preset.tilt_max_rad) * 100)
        self.streams = StreamSchedule(cfg.period_s, cfg.rangefinder_rate_hz)
        self.outbox: list = []
        self.mode = flavor.mode(flavor.boot_mode)
        self.armed = False
        self.failsafe = False
        self.crashed = False
        self.landed = True
        self.t = 0.0
        self.home_x = 0.0
        self.home_alt = cfg.home_alt_m
        p = preset
        # m/s^2, braking the position loop may plan with: a margin below g tan(tilt limit)
        self._accel_max = 0.7 * p.g * math.tan(p.tilt_max_rad)
        self.alt_ctl = AltitudeController(p.mass_kg, p.g, p.thrust_min_n, p.thrust_max_n)
        self.vel_ctl = VelocityController(p.tilt_max_rad)
        self.att_ctl = AttitudeController(p.iyy, p.torque_max_nm)
        self.roll_hold = RateDamper(p.ixx, p.torque_max_nm)
        self.yaw_hold = RateDamper(p.izz, p.torque_max_nm)
        # guidance state
        self._truth = None
        self._hold_x = 0.0
        self._hold_alt = self.home_alt
        self._target: AxisTarget | None = None
        self._target_t = -math.inf
        self._target_x0 = 0.0  # x, alt of the current target when received (ArduPilot extrapolates posvel)
        self._target_alt0 = 0.0
        self._att: tuple[float, float] | None = None  # (pitch rad, thrust 0..1)
        self._att_t = -math.inf
        self._guided_timed_out = False
        self._takeoff_alt: float | None = None
        self._alt_ref = self.home_alt  # m, ramped altitude reference (take-off / land / climb-rate modes)
        self._accel_ff = 0.0
        self._alt_ref_v = 0.0  # m/s, the reference's climb rate in the last period (position targets)
        self._x_ref = 0.0
        self._rtl_phase = ""
        self._landed_since: float | None = None
        self._sp_last_t = -math.inf  # PX4 offboard stream bookkeeping
        self._sp_stream_start = math.inf
        self.thrust_cmd = 0.0
        self.pitch_cmd = 0.0
        self.stats = {"setpoints": 0, "setpoints_ignored": 0, "commands": 0, "unknown_params": 0}

    # ---------------------------------------------------------------- helpers
    def _text(self, severity: int, text: str) -> None:
        log.info("STATUSTEXT %s", text)
        self.outbox.append(Text(severity, text))

    def _ack(self, command: int, result: int, src: tuple[int, int]) -> None:
        self.outbox.append(Ack(command, result, src[0], src[1]))

    @property
    def ekf_ready(self) -> bool:
        return self.t >= self.cfg.ekf_delay_s

    @property
    def mode_name(self) -> str:
        return self.mode.name

    @property
    def landed_state(self) -> int:
        if not self.armed or self.landed:
            return ON_GROUND
        if self._takeoff_alt is not None or self.mode.kind == "takeoff":
            return TAKEOFF
        if self.mode.kind == "land" or self._rtl_phase == "land":
            return LANDING
        return IN_AIR

    @property
    def system_status(self) -> int:
        if self.flavor.is_px4:
            # MavlinkStreamHeartbeat: by arming state; a failsafe shows (CRITICAL) only while armed.
            if not self.armed:
                return fl.STANDBY
            return fl.CRITICAL if self.failsafe or self.crashed else fl.ACTIVE
        # GCS_MAVLINK_Copter::vehicle_system_status(): CRITICAL on a failsafe, STANDBY while land_complete
        # (on the ground, armed or not; disarming sets it), else ACTIVE.
        if self.failsafe or self.crashed:
            return fl.CRITICAL
        return fl.STANDBY if self.landed or not self.armed else fl.ACTIVE

    @property
    def base_mode(self) -> int:
        return self.flavor.base_mode(self.mode, self.armed)

    def _hold_here(self) -> None:
        """Hold at the stopping point (ArduPilot's, so a stop at speed does not overshoot and come back)."""
        tr = self._truth
        if tr is not None:
            a = self._accel_max
            self._hold_x = tr.x + tr.vx * abs(tr.vx) / (2.0 * a)
            self._hold_alt = tr.alt + tr.vz_up * abs(tr.vz_up) / (2.0 * 0.5 * self.preset.g)
        self._alt_ref, self._x_ref = self._hold_alt, self._hold_x

    def _set_mode(self, mode: fl.Mode, reason: str = "") -> None:
        if mode is self.mode:
            return
        self.mode = mode
        self._hold_here()
        self._target = None
        self._att = None
        self._guided_timed_out = False
        self._takeoff_alt = None
        self._rtl_phase = "climb" if mode.kind == "rtl" else ""
        if mode.kind == "takeoff" and self.armed:
            self._start_takeoff(self._px4_takeoff_alt(math.nan))
        self._text(SEV_INFO, f"Mode {mode.name}{(' (' + reason + ')') if reason else ''}")

    def _disarm(self, why: str) -> None:
        if not self.armed:
            return
        self.armed = False
        self._takeoff_alt = None
        self._landed_since = None
        self.alt_ctl.reset()
        self.vel_ctl.reset()
        self.att_ctl.reset()
        self._text(SEV_INFO, f"Disarming motors ({why})" if why else "Disarming motors")

    def _start_takeoff(self, rel_alt: float) -> None:
        tr = self._truth
        alt = tr.alt if tr is not None else self.home_alt
        self._takeoff_alt = self.home_alt + rel_alt
        self._alt_ref = alt
        self._hold_x = tr.x if tr is not None else self.home_x
        self._hold_alt = self._takeoff_alt
        self._target = None
        self._att = None

    def _px4_takeoff_alt(self, p7: float) -> float:
        if math.isfinite(p7) and p7 > 0:
            return p7  # home AMSL is 0 here, so AMSL = relative
        return self.params["MIS_TAKEOFF_ALT"]

    def _px4_stream_age(self, t: float) -> float:
        return t - self._sp_stream_start if t - self._sp_last_t < PX4_STREAM_GAP_S else 0.0

    def start_in_air(self, t: float, truth) -> None:
        """Boot already flying (the thesis's initial state): armed, in the flavor's guided mode (ArduPilot
        GUIDED, PX4 OFFBOARD), cruising at the vehicle's ``vx`` at its altitude until the first setpoint.

        PX4 cannot really boot in OFFBOARD; here its offboard-loss clock starts at boot, as if a companion
        had been streaming before: it must stream within COM_OF_LOSS_T or the failsafe fires as usual.
        """
        self.t = t
        self._truth = truth
        self.armed, self.landed, self.crashed = True, False, False
        px4 = self.flavor.is_px4
        self.mode = self.flavor.mode("OFFBOARD" if px4 else "GUIDED")
        self._hold_x, self._hold_alt = truth.x, truth.alt
        self._alt_ref, self._alt_ref_v = truth.alt, 0.0
        self._landed_since = None
        if px4:
            self._target = fl.AxisTarget(None, truth.vx, truth.alt, 0.0, "axes")
            self._sp_last_t = self._sp_stream_start = t
        else:
            # posvel: ArduPilot moves the target along vx (and stops it after GUID_TIMEOUT, as for any target)
            self._target = fl.AxisTarget(truth.x, truth.vx, truth.alt, 0.0, "posvel")
        self._target_t = t
        self.alt_ctl.reset()
        self.vel_ctl.reset()
        self._text(SEV_INFO, f"Started in the air in {self.mode.name}: {truth.alt:.1f} m, {truth.vx:.1f} m/s")

    # ---------------------------------------------------------------- incoming (SI)
    def handle_command(self, t: float, command: int, p: tuple, src: tuple[int, int]) -> None:
        self.t = t
        self.stats["commands"] += 1
        if command == CMD_ARM_DISARM:
            self._cmd_arm(p, src)
        elif command == CMD_NAV_TAKEOFF:
            self._cmd_takeoff(p, src)
        elif command == CMD_DO_SET_MODE:
            self._cmd_set_mode(p, src)
        elif command == CMD_NAV_LAND:
            self._request_mode("AUTO.LAND" if self.flavor.is_px4 else "LAND", command, src)
        elif command == CMD_NAV_RTL:
            self._request_mode("AUTO.RTL" if self.flavor.is_px4 else "RTL", command, src)
        elif command == CMD_SET_MESSAGE_INTERVAL:
            mid, interval = int(p[0]), p[1]
            self.streams.set_interval(mid, interval)
            self._ack(command, fl.ACCEPTED, src)
        elif command == CMD_GET_MESSAGE_INTERVAL:
            self._ack(command, fl.ACCEPTED, src)
            self.outbox.append(MessageInterval(int(p[0]), self.streams.interval_us(int(p[0]))))
        elif command == CMD_REQUEST_MESSAGE:
            mid = int(p[0])
            from sitl.autopilot.codec import REQUESTABLE

            if mid in REQUESTABLE:
                self._ack(command, fl.ACCEPTED, src)
                self.outbox.append(SendMessage(mid))
            else:
                self._ack(command, fl.UNSUPPORTED, src)
        elif command == CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._ack(command, fl.ACCEPTED, src)
            self.outbox.append(SendMessage(148))
        elif command == CMD_GET_HOME_POSITION:
            self._ack(command, fl.ACCEPTED, src)
            self.outbox.append(SendMessage(242))
        else:
            log.info("unsupported command %d", command)
            self._ack(command, fl.UNSUPPORTED, src)

    def _cmd_arm(self, p: tuple, src) -> None:
        arm = p[0] >= 0.5
        force = abs(p[1] - fl.FORCE_MAGIC) < 0.5
        px4 = self.flavor.is_px4
        if not arm:
            if not self.armed:
                self._ack(CMD_ARM_DISARM, fl.ACCEPTED, src)
                return
            if not self.landed and not force:
                self._text(SEV_WARNING, "Disarming denied: not landed" if px4 else "Disarm: not landed")
                self._ack(CMD_ARM_DISARM, fl.TEMPORARILY_REJECTED if px4 else fl.FAILED, src)
                return
            self._disarm("command")
            self._ack(CMD_ARM_DISARM, fl.ACCEPTED, src)
            return
        if self.armed:
            self._ack(CMD_ARM_DISARM, fl.ACCEPTED, src)
            return
        refusal = None
        if not force:
            if px4:
                if not self.ekf_ready or (
                    self.mode.kind == "offboard" and self._px4_stream_age(self.t) < PX4_OFFBOARD_ARM_S
                ):
                    refusal = "Arming denied: Resolve system health failures first"
            else:
                if not self.ekf_ready:
                    refusal = "PreArm: Need Position Estimate"
                elif not self.mode.armable:
                    refusal = "Arm: Mode not armable"
        if refusal:
            self._text(SEV_CRITICAL, refusal)
            self._ack(CMD_ARM_DISARM, fl.TEMPORARILY_REJECTED if px4 else fl.FAILED, src)
            return
        self.armed = True
        self.crashed = False
        tr = self._truth
        if tr is not None:
            self.home_x = tr.x
            self.home_alt = tr.alt
        self._hold_here()
        self._landed_since = self.t
        self.alt_ctl.reset()
        self.vel_ctl.reset()
        self._text(SEV_INFO, "Armed by external command" if px4 else "Arming motors")
        self._ack(CMD_ARM_DISARM, fl.ACCEPTED, src)
        if self.mode.kind == "takeoff":
            self._start_takeoff(self._px4_takeoff_alt(math.nan))

    def _cmd_takeoff(self, p: tuple, src) -> None:
        if self.flavor.is_px4:
            if not self.ekf_ready:
                self._text(SEV_CRITICAL, "Takeoff denied: no position estimate")
                self._ack(CMD_NAV_TAKEOFF, fl.TEMPORARILY_REJECTED, src)
                return
            alt = self._px4_takeoff_alt(p[6])
            self._ack(CMD_NAV_TAKEOFF, fl.ACCEPTED, src)
            self._set_mode(self.flavor.mode("AUTO.TAKEOFF"), "takeoff command")
            if self.armed:
                self._start_takeoff(alt)
            return
        # ArduCopter do_user_takeoff: armed, a mode with user take-off, not already flying.
        if not self.armed:
            self._text(SEV_WARNING, "Takeoff: vehicle not armed")
            self._ack(CMD_NAV_TAKEOFF, fl.FAILED, src)
        elif self.mode.name not in ("GUIDED", "LOITER", "ALT_HOLD"):
            self._text(SEV_WARNING, f"Takeoff: not supported in {self.mode.name}")
            self._ack(CMD_NAV_TAKEOFF, fl.FAILED, src)
        elif not self.landed:
            self._text(SEV_WARNING, "Takeoff: already flying")
            self._ack(CMD_NAV_TAKEOFF, fl.FAILED, src)
        else:
            alt = p[6] if math.isfinite(p[6]) else 0.0
            if alt <= 0:
                self._ack(CMD_NAV_TAKEOFF, fl.FAILED, src)
                return
            self._start_takeoff(alt)
            self._text(SEV_INFO, f"Takeoff to {alt:.1f} m")
            self._ack(CMD_NAV_TAKEOFF, fl.ACCEPTED, src)

    def _cmd_set_mode(self, p: tuple, src) -> None:
        custom = fl.px4_mode(int(p[1]), int(p[2])) if self.flavor.is_px4 else int(p[1])
        self.set_mode_request(custom, src, CMD_DO_SET_MODE)

    def _request_mode(self, name: str, command: int, src) -> None:
        self.set_mode_request(self.flavor.mode(name).custom_mode, src, command)

    def set_mode_request(self, custom_mode: int, src, command: int = CMD_DO_SET_MODE) -> None:
        """DO_SET_MODE / SET_MODE. PX4 answers twice: the receiver's ACCEPTED, then the commander's."""
        px4 = self.flavor.is_px4
        if px4:
            self._ack(command, fl.ACCEPTED, src)
        mode = self.flavor.mode_by_number(custom_mode)
        refusal, result = None, fl.FAILED
        if mode is None:
            refusal = (
                f"Unknown mode {custom_mode:#x}" if px4 else f"Flight mode change failed ({custom_mode})"
            )
            result = fl.DENIED if px4 else fl.FAILED
        elif mode.needs_position and not self.ekf_ready:
            refusal = (
                "Switching to " + mode.name + " is currently not available"
                if px4
                else f"Flight mode change failed: {mode.name} requires position"
            )
            result = fl.TEMPORARILY_REJECTED if px4 else fl.FAILED
        elif (
            px4
            and mode.kind == "offboard"
            and not self.landed
            and self._px4_stream_age(self.t) < PX4_OFFBOARD_AIR_S
        ):
            refusal = "Switching to Offboard is currently not available"
            result = fl.TEMPORARILY_REJECTED
        if refusal:
            self._text(SEV_CRITICAL, refusal)
            self._ack(command, result, src)
            return
        self.failsafe = False
        self._set_mode(mode)
        self._ack(command, fl.ACCEPTED, src)

    def handle_position_target(
        self,
        t: float,
        frame: int,
        type_mask: int,
        x: float,
        y: float,
        alt: float,
        vx: float,
        vy: float,
        vz_up: float,
    ) -> None:
        """SET_POSITION_TARGET_LOCAL_NED in SI (alt up, vz up). Frames 1, 7, 8, 9 (yaw is 0 here)."""
        self.t = t
        self._px4_note_setpoint(t)
        tr = self._truth
        px4 = self.flavor.is_px4
        if px4:
            if self.mode.kind != "offboard":
                return  # PX4 keeps the stream for the offboard checks but flies it only in OFFBOARD
        elif self.mode.kind != "guided":
            self.stats["setpoints_ignored"] += 1
            return
        # ArduCopter adds the vehicle's position for LOCAL_OFFSET_NED, BODY_NED and BODY_OFFSET_NED (yaw is 0
        # here, so the body rotation is the identity); PX4 here: offsets for 7 and 9.
        relative = (7, 9) if px4 else (7, 8, 9)
        if frame in relative and tr is not None:
            x, alt = x + tr.x, alt + tr.alt
        elif frame not in (1, 7, 8, 9):
            self.stats["setpoints_ignored"] += 1
            log.info("position target in unsupported frame %d", frame)
            if px4:
                return
            type_mask = 0xFFFF  # ArduCopter: "input is not valid so stop"
        target = fl.interpret_position_target(self.flavor, type_mask, x, vx, alt, vz_up)
        self.stats["setpoints"] += 1
        self._takeoff_alt = None
        self._att = None
        self._guided_timed_out = False
        prev = self._target
        was_stopped = prev is None or prev.kind in ("stop", "accel")
        if target.kind in ("stop", "accel") and (prev is None or not was_stopped):
            self._hold_here()
        climb_only = target.kind == "vel" or (target.kind == "axes" and target.alt is None)
        if climb_only and (was_stopped or prev.alt is not None):
            # a climb-rate target starts integrating from where the vehicle is
            self._alt_ref = tr.alt if tr is not None else self._hold_alt
        elif not climb_only and target.alt is not None and (prev is None or prev.alt is None):
            # a position target is approached from where the vehicle is (the reference moves toward it)
            self._alt_ref = tr.alt if tr is not None else self._hold_alt
            self._alt_ref_v = tr.vz_up if tr is not None else 0.0
        if (
            target.kind == "axes"
            and target.x is None
            and target.vx is None
            and tr is not None
            and (self._target is None or self._target.x is not None or self._target.vx is not None)
        ):
            self._hold_x = tr.x
        self._target = target
        self._target_t = t

    def handle_attitude_target(self, t: float, type_mask: int, q: tuple, thrust: float) -> bool:
        """SET_ATTITUDE_TARGET; returns False when rejected (MAVLINK.md §3)."""
        self.t = t
        self._px4_note_setpoint(t)
        if self.flavor.is_px4:
            if self.mode.kind != "offboard":
                return True
        elif self.mode.kind != "guided":
            self.stats["setpoints_ignored"] += 1
            return False
        w, qx, qy, qz = q
        norm = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
        if (
            type_mask & 64
            or (type_mask & 128 and not self.flavor.is_px4)
            or abs(norm - 1.0) > 1e-3
            or not math.isfinite(thrust)
        ):
            self.stats["setpoints_ignored"] += 1
            return False
        sinp = 2.0 * (w * qy - qz * qx)
        pitch = math.asin(max(-1.0, min(1.0, sinp)))
        tilt = self.preset.tilt_max_rad
        pitch = max(-tilt, min(tilt, pitch))
        if self._att is None and self._truth is not None:
            self._alt_ref = self._truth.alt
        self._att = (pitch, min(max(thrust, 0.0), 1.0) if self.cfg.attitude_thrust_clamp else thrust)
        self._att_t = t
        self._takeoff_alt = None
        self._target = None
        self._guided_timed_out = False
        self.stats["setpoints"] += 1
        return True

    def _px4_note_setpoint(self, t: float) -> None:
        if t - self._sp_last_t >= PX4_STREAM_GAP_S:
            self._sp_stream_start = t
        self._sp_last_t = t

    def handle_param_set(self, name: str, value: float) -> None:
        if name not in self.params:
            self.stats["unknown_params"] += 1
            log.warning("PARAM_SET for unknown parameter %r ignored (no answer, as the autopilots do)", name)
            return
        self.params[name] = float(value)
        self._param_out(name)

    def handle_param_read(self, name: str, index: int) -> None:
        names = list(self.params)
        if 0 <= index < len(names) and not name:
            name = names[index]
        if name not in self.params:
            self.stats["unknown_params"] += 1
            log.warning("PARAM_REQUEST_READ for unknown parameter %r (index %d): no answer", name, index)
            return
        self._param_out(name)

    def handle_param_list(self) -> None:
        for name in self.params:
            self._param_out(name)

    def _param_out(self, name: str) -> None:
        names = list(self.params)
        self.outbox.append(
            ParamOut(name, self.params[name], self.flavor.params[name].ptype, names.index(name), len(names))
        )

    def handle_timesync(self, t: float, tc1: int, ts1: int) -> None:
        if tc1 == 0:
            self.outbox.append(TimesyncOut(int(t * 1e9), ts1))

    # ---------------------------------------------------------------- events from the world
    def on_crash(self, t: float) -> None:
        self.crashed = True
        self._text(SEV_CRITICAL, "Crash: Disarming")
        self._disarm("crash")

    # ---------------------------------------------------------------- the loops (physics rate)
    def update(self, t: float, dt: float, truth, landed: bool) -> tuple[float, float]:
        """Guidance, position/velocity and altitude loops, once per control period ``dt`` (the thesis runs its
        PID at 0.01 s): returns (thrust N, pitch command rad), held until the next period; ``attitude()``
        then tracks the pitch command at the physics rate."""
        self.t = t
        self._truth = truth
        self.landed = landed
        if not self.armed:
            self.thrust_cmd = 0.0
            return 0.0, 0.0
        self._timeouts(t)
        if not self.armed:
            self.thrust_cmd = 0.0
            return 0.0, 0.0
        p = self.preset
        kind = self.mode.kind
        pitch_cmd = None  # rad; None = from the velocity loop
        thrust_direct = None  # N; None = from the altitude loop
        climb_ff = 0.0
        self._accel_ff = 0.0  # m/s^2, set by _alt_toward while it shapes a gap
        x_t = self._hold_x
        vx_ff = 0.0
        alt_t = self._hold_alt
        if kind == "stabilize":
            # No RC in the SITL: throttle at minimum, level.
            thrust_direct, pitch_cmd = p.thrust_min_n, 0.0
        elif kind == "althold":
            pitch_cmd = 0.0
        elif self._takeoff_alt is not None:
            climb = self.flavor.takeoff_speed_mps
            self._alt_ref = min(self._alt_ref + climb * dt, self._takeoff_alt)
            alt_t, climb_ff = self._alt_ref, (climb if self._alt_ref < self._takeoff_alt else 0.0)
            if truth.alt >= self._takeoff_alt - 0.1:
                self._hold_alt = alt_t = self._takeoff_alt
                self._takeoff_alt = None
                self._text(SEV_INFO, "Takeoff complete")
                if kind == "takeoff":
                    self._set_mode(self.flavor.mode("AUTO.LOITER"), "takeoff complete")
        elif kind in ("guided", "offboard"):
            if self._att is not None:
                pitch_cmd, thrust01 = self._att
                if self.flavor.is_px4 or int(self.params.get("GUID_OPTIONS", 0)) & 8:
                    thrust_direct = thrust01 * p.thrust_max_n
                else:
                    climb_ff = fl.ardupilot_climb_rate(
                        thrust01, self.flavor.max_climb_mps, self.flavor.max_descent_mps
                    )
                    self._alt_ref += climb_ff * dt
                    alt_t = self._alt_ref
            elif self._target is not None:
                x_t, vx_ff, alt_t, climb_ff = self._track_target(t, dt, truth)
        elif kind == "land":
            x_t, alt_t, climb_ff = self._land_ref(dt, truth)
        elif kind == "rtl":
            x_t, vx_ff, alt_t, climb_ff = self._rtl_ref(dt, truth)
        # "hold": the defaults (hold point)

        if landed and thrust_direct is None and alt_t <= truth.alt + 0.05 and climb_ff <= 0.0:
            # Ground idle: nothing asks to climb, so do not push against the ground or wind up.
            self.alt_ctl.reset()
            self.vel_ctl.reset()
            thrust_direct, pitch_cmd = p.thrust_min_n, 0.0
        if pitch_cmd is None:
            vx_cmd = (
                vx_ff
                if x_t is None
                else vx_ff + sqrt_controller(x_t - truth.x, self.flavor.pos_p, self._accel_max)
            )
            ms = self.flavor.max_speed_mps
            vx_cmd = ms if vx_cmd > ms else -ms if vx_cmd < -ms else vx_cmd
            pitch_cmd = self.vel_ctl.update(dt, vx_cmd, truth.vx)
        if thrust_direct is None:
            u = self.alt_ctl.update(dt, alt_t, climb_ff, truth.alt, truth.vz_up, self._accel_ff)
        else:
            u = thrust_direct
        self.thrust_cmd = u
        self.pitch_cmd = pitch_cmd
        return u, pitch_cmd

    def attitude(self, dt: float, truth) -> tuple[float, float, float]:
        """Attitude loop at the physics rate on the latest pitch command: (tau_roll, tau_pitch, tau_yaw)."""
        if not self.armed:
            return 0.0, 0.0, 0.0
        tau_p = self.att_ctl.update(dt, self.pitch_cmd, truth.pitch)
        if truth.roll == 0.0 and truth.roll_rate == 0.0 and truth.yaw == 0.0 and truth.yaw_rate == 0.0:
            return 0.0, tau_p, 0.0  # planar model: nothing to level
        return (
            self.roll_hold.update(0.0, truth.roll, truth.roll_rate),
            tau_p,
            self.yaw_hold.update(0.0, truth.yaw, truth.yaw_rate),
        )

    def _track_target(self, t: float, dt: float, truth) -> tuple:
        tg = self._target
        age = t - self._target_t
        if self.flavor.is_px4:
            x_t = tg.x if tg.x is not None else (None if tg.vx is not None else self._hold_x)
            vx_ff = tg.vx or 0.0
            if tg.alt is not None:
                return (x_t, vx_ff, *self._alt_toward(dt, tg.alt, tg.vz_up or 0.0))
            if tg.vz_up is not None:
                return (x_t, vx_ff, *self._alt_climb(dt, tg.vz_up))
            return x_t, vx_ff, self._hold_alt, 0.0
        kind = tg.kind
        if kind == "posvel":
            # ArduPilot moves the position target along the velocity until GUID_TIMEOUT zeroes the velocity.
            tmo = self.params["GUID_TIMEOUT"]
            run = min(age, tmo) if tmo > 0 else age
            vx = tg.vx if age <= tmo or tmo <= 0 else 0.0
            vz = tg.vz_up if age <= tmo or tmo <= 0 else 0.0
            return (tg.x + tg.vx * run, vx, *self._alt_toward(dt, tg.alt + tg.vz_up * run, vz))
        if kind == "pos":
            return (tg.x, 0.0, *self._alt_toward(dt, tg.alt, 0.0))
        if kind == "vel":
            return (None, tg.vx, *self._alt_climb(dt, tg.vz_up))
        return self._hold_x, 0.0, self._hold_alt, 0.0

    def _alt_climb(self, dt: float, vz_up: float) -> tuple[float, float]:
        """A climb-rate target: the reference integrates it, limited to the flavor's climb/descent speeds."""
        fv = self.flavor
        v = min(max(vz_up, -fv.max_descent_mps), fv.max_climb_mps)
        self._alt_ref += v * dt
        self._alt_ref_v = v
        return self._alt_ref, v

    def _alt_toward(self, dt: float, alt_target: float, vz_ff: float) -> tuple[float, float]:
        """Move the altitude reference toward a position target: (reference m, its climb rate m/s).

        Both autopilots turn a position error into a *velocity* demand and limit it: PX4's
        PositionControl::_positionControl adds the P term to the feed-forward and constrains the sum to
        [-MPC_Z_VEL_MAX_DN, MPC_Z_VEL_MAX_UP]; ArduPilot's AC_PosControl shapes it to WPNAV_SPEED_UP/DN.
        The thesis altitude PID here acts on position directly, so a far target (PX4's take-off setpoint
        at 40 m) must not reach it as a step: the reference moves with the feed-forward, closes the rest
        at constant braking (sqrt controller, so it stops on the target) and never faster than the limits.
        A target consistent with its own climb rate (the companion's stream) is tracked exactly.
        """
        fv = self.flavor
        a = fv.accel_z_mps2
        e = alt_target - (self._alt_ref + vz_ff * dt)  # what the feed-forward alone would leave
        ae = abs(e)
        corr = min(ae / dt, math.sqrt(2.0 * a * ae))
        v = vz_ff + (corr if e >= 0.0 else -corr)
        if ae > ALT_SYNC_M:  # closing a gap: the reference also accelerates at most at the braking rate
            v0 = self._alt_ref_v
            v = min(max(v, v0 - a * dt), v0 + a * dt)
            v = min(max(v, -fv.max_descent_mps), fv.max_climb_mps)
            self._accel_ff = (v - v0) / dt  # so the PID does not lag the shaped reference and overshoot
        else:
            v = min(max(v, -fv.max_descent_mps), fv.max_climb_mps)
        self._alt_ref += v * dt
        self._alt_ref_v = v
        return self._alt_ref, v

    def _land_ref(self, dt: float, truth) -> tuple:
        v = self.flavor.land_speed_mps
        self._alt_ref = max(min(self._alt_ref, truth.alt + 1.0) - v * dt, truth.alt - 2.0)
        return self._hold_x, self._alt_ref, -v

    def _rtl_ref(self, dt: float, truth) -> tuple:
        fv = self.flavor
        rtl_alt = self.home_alt + (
            self.params["RTL_RETURN_ALT"] if fv.is_px4 else self.params["RTL_ALT"] / 100
        )
        rtl_alt = max(rtl_alt, self._hold_alt)
        if self._rtl_phase == "climb":
            self._alt_ref = min(self._alt_ref + fv.max_climb_mps * dt, rtl_alt)
            if truth.alt >= rtl_alt - 0.5:
                self._rtl_phase = "return"
                self._x_ref = truth.x
            return self._hold_x, 0.0, self._alt_ref, fv.max_climb_mps if self._alt_ref < rtl_alt else 0.0
        if self._rtl_phase == "return":
            d = self.home_x - self._x_ref
            step = fv.return_speed_mps * dt
            self._x_ref = self.home_x if abs(d) <= step else self._x_ref + math.copysign(step, d)
            if abs(truth.x - self.home_x) < 1.0 and abs(truth.vx) < 0.5:
                self._rtl_phase = "land"
                self._hold_x = self.home_x
                self._alt_ref = truth.alt
            vff = 0.0 if self._x_ref == self.home_x else math.copysign(fv.return_speed_mps, d)
            return self._x_ref, vff, self._alt_ref, 0.0
        x_t, alt_t, climb = self._land_ref(dt, truth)
        return x_t, 0.0, alt_t, climb

    def _timeouts(self, t: float) -> None:
        fv = self.flavor
        # landing complete / auto-disarm
        if self.landed:
            if self._landed_since is None:
                self._landed_since = t
            landing = self.mode.kind == "land" or self._rtl_phase == "land"
            if landing and self._takeoff_alt is None:
                delay = self.params.get("COM_DISARM_LAND", 0.0) if fv.is_px4 else 0.0
                if t - self._landed_since >= delay:
                    self._text(SEV_INFO, "Land complete" if not fv.is_px4 else "Landing detected")
                    self._disarm("landed")
                    return
            delay = self.params["COM_DISARM_PRFLT"] if fv.is_px4 else self.params["DISARM_DELAY"]
            if delay > 0 and self._takeoff_alt is None and t - self._landed_since >= delay:
                self._disarm("auto disarm")
                return
        else:
            self._landed_since = None
        kind = self.mode.kind
        if fv.is_px4:
            if kind == "offboard" and t - self._sp_last_t > self.params["COM_OF_LOSS_T"]:
                action = int(self.params["COM_OBL_RC_ACT"])
                target = {4: "AUTO.LAND", 5: "AUTO.LOITER"}.get(action, "AUTO.RTL")
                self._text(SEV_CRITICAL, "Failsafe activated: offboard control lost")
                self._set_mode(fv.mode(target), "offboard loss")
                self.failsafe = True
            return
        if kind == "guided" and not self._guided_timed_out:
            tmo = self.params["GUID_TIMEOUT"]
            if tmo <= 0:
                return
            if self._att is not None and t - self._att_t > tmo:
                # ArduPilot: level and hold altitude.
                self._guided_timed_out = True
                self._att = None
                self._hold_here()
                self._text(SEV_WARNING, "GUIDED: attitude target timeout, holding")
            elif self._target is not None and self._target.kind == "vel" and t - self._target_t > tmo:
                self._guided_timed_out = True
                self._target = None
                self._hold_here()
                self._text(SEV_WARNING, "GUIDED: velocity target timeout, stopping")

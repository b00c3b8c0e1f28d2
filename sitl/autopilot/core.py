"""The emulated autopilot: arming, modes, take-off/land/RTL, setpoint handling, timeouts and failsafes.

SI in, SI out: ``sitl.autopilot.codec`` turns MAVLink into the ``handle_*`` calls here and turns the
``outbox`` (acks, texts, parameter values, requested messages) back into MAVLink. ``update()`` runs at the
physics rate and returns the wrench (thrust [N], roll/pitch/yaw torques [N m]) from the inner loops of
``sitl.autopilot.control``. Where the autopilots differ, the flavor's rules (``self.rules``, see
``sitl.autopilot.rules``) decide; this state machine never branches on the flavor itself.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from sitl.autopilot import mission as M
from sitl.autopilot import protocol as P
from sitl.autopilot.auto import AutoNav
from sitl.autopilot.control import (
    HORIZONTAL_GAINS_6DOF,
    VELOCITY_GAINS,
    AltitudeController,
    AttitudeController,
    RateDamper,
    VelocityController,
)
from sitl.autopilot.geo import HOME_AMSL_M, local_to_global
from sitl.autopilot.rules import AxisTarget, Flavor, Mode
from sitl.autopilot.streams import REQUESTABLE, StreamSchedule

log = logging.getLogger(__name__)

ALT_SYNC_M = 0.01  # m, a position target this close to the reference's own prediction is tracked as sent
QUATERNION_TOL = 1e-3  # |q| - 1 beyond this: SET_ATTITUDE_TARGET rejected (ArduPilot's check)
TAKEOFF_DONE_M = 0.1  # m below the take-off altitude that counts as reached
GROUND_IDLE_M = 0.05  # m, an altitude target this close above the ground while landed: stay idle
RTL_AT_ALT_M = 0.5  # m below the RTL altitude that ends the climb
RTL_AT_HOME_M, RTL_AT_HOME_MPS = 1.0, 0.5  # m, m/s: close and slow enough over home to land
BRAKE_ACCEL_FRACTION = 0.7  # of g tan(tilt limit): the braking the position loop plans with
VERTICAL_BRAKE_G = 0.5  # of g: the vertical braking the stopping point assumes
SUPPORTED_FRAMES = (P.FRAME_LOCAL_NED, P.FRAME_LOCAL_OFFSET_NED, P.FRAME_BODY_NED, P.FRAME_BODY_OFFSET_NED)
# Yaw, the axis both autopilots give the least authority (their mixers give it the headroom thrust, roll and
# pitch leave: ArduCopter MOT_YAW_HEADROOM, PX4's yaw reduction under saturation). As ArduCopter's attitude
# controller shapes it: the angle error -> a rate demand through the sqrt controller (ATC_ANG_YAW_P 4.5 /s),
# at most YAW_SLEW_RAD_S (PX4 MPC_YAWRAUTO_MAX 45 deg/s; ArduCopter ATC_SLEW_YAW 60 deg/s), changing at most
# at the acceleration YAW_TORQUE_SHARE of the rotors' drag torque at hover gives (ATC_ACCEL_Y_MAX), so a
# turn never takes the thrust's rotor speed; a rate loop of YAW_RATE_BW tracks it (the torque limit's
# full authority left for disturbances).
YAW_TORQUE_SHARE = 0.25
YAW_ANGLE_P = 4.5  # 1/s
YAW_SLEW_RAD_S = math.radians(45.0)
YAW_RATE_BW = 8.0  # 1/s, as the roll damper's (RateDamper)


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
    home_x_m: float = 0.0  # m, the start point along track (home until arming sets it)
    rangefinder_min_m: float = 0.2
    rangefinder_max_m: float = 70.0
    rangefinder_orient: int = P.SENSOR_ROTATION_CUSTOM  # MAV_SENSOR_ORIENTATION reported
    rangefinder_rate_hz: float = 100.0
    period_s: float = 0.01
    # Research option (thesis "without input constraints"): SET_ATTITUDE_TARGET thrust is not clamped to
    # 0..1 before scaling by the maximum thrust (MAVLink's float carries any value). Real autopilots clamp.
    attitude_thrust_clamp: bool = True
    # Stream only HEARTBEAT until a client asks (SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM), as ArduCopter
    # does; applies to flavors whose rules say so (ArduPilot). Off by default: the emulator's own defaults.
    streams_until_asked: bool = False
    # The hover throttle parameter reported (MOT_THST_HOVER / MPC_THR_HOVER) = the preset's true hover x this:
    # ArduCopter learns MOT_THST_HOVER in flight and stores it (MOT_HOVER_LEARN), so at boot it is the last
    # flight's, not this one's (real ArduCopter SITL hovers at 0.36 with MOT_THST_HOVER 0.39).
    hover_param_scale: float = 1.0
    # The RC input's throttle channel (us): ArduCopter's SITL without a ground station's RC reports 8
    # channels with the throttle at RC3_MIN (measured on ArduCopter 4.7 SITL), so its LOITER descends.
    # None: no RC receiver (RC_CHANNELS chancount 0).
    rc_throttle_pwm: int | None = 1000
    # The vehicle has roll, yaw and an east axis (sitl.dynamics.full): both horizontal velocity loops, with
    # HORIZONTAL_GAINS_6DOF, turned into pitch and roll by the yaw. False (the planar model): B.5's north
    # loop alone, the thesis's.
    six_dof: bool = False


# RC_CHANNELS of ArduCopter 4.7's SITL without a ground station's RC (measured): sticks centred, the throttle
# (replaced by ``rc_throttle_pwm`` on RCMAP_THROTTLE) at minimum, channel 5 (flight mode) 1800
SITL_RC_PWM = (1500, 1500, 1000, 1500, 1800, 1000, 1000, 1800)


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
        self.rules = flavor.rules(self)
        self.params: dict[str, float] = {k: float(p.value) for k, p in flavor.params.items()}
        self.rules.init_params(self.params, cfg, preset)
        self.streams = StreamSchedule(
            cfg.period_s,
            cfg.rangefinder_rate_hz,
            self.rules.default_streams,
            unasked=cfg.streams_until_asked and self.rules.quiet_until_asked,
        )
        self.outbox: list = []
        self.mode = flavor.mode(flavor.boot_mode)
        self.armed = False
        self.failsafe = False
        self.crashed = False
        self.landed = True
        self.t = 0.0
        self.home_x = cfg.home_x_m
        self.home_y = 0.0  # m east (the start is on the track's line; arming sets it)
        self.home_alt = cfg.home_alt_m
        self.reading = None  # the latest rangefinder Reading (the simulator sets it; AUTO's surface tracking)
        # the mission (``sitl.autopilot.mission``) and AUTO flying it (``sitl.autopilot.auto``)
        self.mission = M.MissionStore(
            self.rules.mission_policy, self._home_item, lambda text: self.text(P.SEV_INFO, text)
        )
        self.auto: AutoNav | None = None
        self._auto_y = (0.0, 0.0)  # (y target, vy) AUTO gave this period
        p = preset
        # m/s^2, braking the position loop may plan with: a margin below g tan(tilt limit)
        self._accel_max = BRAKE_ACCEL_FRACTION * p.g * math.tan(p.tilt_max_rad)
        self._v_dem: list[tuple[float, float] | None] = [None, None]  # (t, m/s): the shaped demands
        self.alt_ctl = AltitudeController(p.mass_kg, p.g, p.thrust_min_n, p.thrust_max_n)
        gains = HORIZONTAL_GAINS_6DOF if cfg.six_dof else VELOCITY_GAINS
        self.vel_ctl = VelocityController(p.tilt_max_rad, gains)  # north
        self.vel_ctl_y = VelocityController(p.tilt_max_rad, gains)  # east (6-DOF physics only)
        self.att_ctl = AttitudeController(
            p.iyy, p.torque_max_nm, motor_tau_s=p.motor_tau_s, angle_p_per_s=p.angle_p_per_s
        )
        self.roll_hold = RateDamper(p.ixx, p.torque_max_nm)
        hover_yaw_nm = p.drag_factor_d * p.mass_kg * p.g / p.thrust_factor_b
        self._yaw_accel = YAW_TORQUE_SHARE * hover_yaw_nm / p.izz  # rad/s^2, a turn's acceleration
        self._yaw_rate_dem = 0.0  # rad/s, the shaped yaw rate demand
        # guidance state (the rules read hold_x/hold_alt/target/target_t; only this class writes them)
        self._truth = None
        self.hold_x = cfg.home_x_m
        self.hold_y = 0.0  # m east: the hold point (6-DOF physics; the planar model has no east axis)
        self.hold_alt = self.home_alt
        self.target: AxisTarget | None = None
        self.target_t = -math.inf
        self._att: tuple[float, float, float] | None = None  # (pitch rad, thrust 0..1, roll rad)
        self._att_t = -math.inf
        self.guided_timed_out = False
        # a fault (sitl.autopilot.attfault): attitude targets are taken, their thrust flown, their pitch and
        # roll not (the sim sets it while the fault lasts)
        self.attitude_frozen = False
        self._timesync_t = 0.0  # the autopilot's last own TIMESYNC request (rules.timesync_request_s)
        self._takeoff_alt: float | None = None
        self._alt_ref = self.home_alt  # m, ramped altitude reference (take-off / land / climb-rate modes)
        self._accel_ff = 0.0
        self._alt_ref_v = 0.0  # m/s, the reference's climb rate in the last period (position targets)
        self._x_ref = 0.0
        self._rtl_phase = ""
        self._landed_since: float | None = None
        self.thrust_cmd = 0.0
        self.pitch_cmd = 0.0
        self.roll_cmd = 0.0
        self.yaw_target = 0.0  # rad: held unless a target carries a yaw
        self.stats = {
            "setpoints": 0,
            "setpoints_ignored": 0,
            "invalid_setpoints": 0,
            "commands": 0,
            "unknown_params": 0,
        }

    # ---------------------------------------------------------------- the rules' API
    def text(self, severity: int, text: str) -> None:
        log.info("STATUSTEXT %s", text)
        self.outbox.append(Text(severity, text))

    def ack(self, command: int, result: int, src: tuple[int, int]) -> None:
        self.outbox.append(Ack(command, result, src[0], src[1]))

    @property
    def ekf_ready(self) -> bool:
        return self.t >= self.cfg.ekf_delay_s

    @property
    def mode_name(self) -> str:
        return self.mode.name

    def rc_throttle(self) -> int | None:
        """The RC throttle channel (us), None without an RC receiver."""
        return self.cfg.rc_throttle_pwm

    def rc_channels(self) -> tuple[int, ...]:
        """RC_CHANNELS' channel values (us); () without an RC receiver."""
        pwm = self.cfg.rc_throttle_pwm
        if pwm is None:
            return ()
        ch = list(SITL_RC_PWM)
        n = int(self.params.get("RCMAP_THROTTLE", 3))
        if 1 <= n <= len(ch):
            ch[n - 1] = int(pwm)
        return tuple(ch)

    @property
    def attitude_target_t(self) -> float | None:
        """Time of the attitude target being flown (None: none)."""
        return None if self._att is None else self._att_t

    @property
    def landed_state(self) -> int:
        if not self.armed or self.landed:
            return P.ON_GROUND
        if self._takeoff_alt is not None or self.mode.kind == "takeoff":
            return P.TAKEOFF
        if self.mode.kind == "land" or self._rtl_phase == "land" or self._auto_landing:
            return P.LANDING
        return P.IN_AIR

    @property
    def system_status(self) -> int:
        return self.rules.system_status()

    @property
    def base_mode(self) -> int:
        return self.rules.base_mode(self.mode, self.armed)

    @property
    def _auto_landing(self) -> bool:
        return self.auto is not None and self.auto.landing

    def hold_here(self) -> None:
        """Hold at the stopping point (ArduPilot's, so a stop at speed does not overshoot and come back)."""
        tr = self._truth
        if tr is not None:
            a = self._accel_max
            self.hold_x = tr.x + tr.vx * abs(tr.vx) / (2.0 * a)
            self.hold_y = tr.y + tr.vy * abs(tr.vy) / (2.0 * a)
            self.hold_alt = tr.alt + tr.vz_up * abs(tr.vz_up) / (2.0 * VERTICAL_BRAKE_G * self.preset.g)
        self._alt_ref, self._x_ref = self.hold_alt, self.hold_x

    @property
    def takeoff_alt(self) -> float | None:
        """m, the take-off altitude being climbed to (None: no take-off running)."""
        return self._takeoff_alt

    def begin_land(self, truth) -> None:
        """Start a descent from where the vehicle is (AUTO's NAV_LAND / RTL)."""
        self._alt_ref = truth.alt

    def land_ref(self, dt: float, truth) -> tuple:
        """The landing descent this period: (x target, altitude reference, climb)."""
        return self._land_ref(dt, truth)

    def _home_item(self) -> M.Item:
        """ArduPilot's mission item 0: the current home (MISSION_ITEM_INT, GLOBAL frame, AMSL)."""
        lat, lon = local_to_global(self.home_x, self.home_y)
        return M.Item(
            0,
            M.FRAME_GLOBAL,
            M.NAV_WAYPOINT,
            x=int(round(lat * 1e7)),
            y=int(round(lon * 1e7)),
            z=HOME_AMSL_M + self.home_alt,
        )

    def start_mission(self, truth) -> None:
        """Fly the stored mission from its current item (AUTO entered in the air, MISSION_START, or PX4
        armed in AUTO.MISSION)."""
        if self.auto is None:
            self.auto = AutoNav(self, self.mission, self.rules.auto_config())
        self.auto.start(truth)

    def end_setpoint(self, why: str) -> None:
        """The guided setpoint timed out: hold where the vehicle can stop (ArduPilot GUID_TIMEOUT)."""
        self.guided_timed_out = True
        self._att = None
        self.target = None
        self.hold_here()
        self.text(P.SEV_WARNING, why)

    def set_mode(self, mode: Mode, reason: str = "") -> None:
        if mode is self.mode:
            return
        self.mode = mode
        self.hold_here()
        self.target = None
        self._att = None
        self.guided_timed_out = False
        self._takeoff_alt = None
        self._rtl_phase = "climb" if mode.kind == "rtl" else ""
        self.auto = None
        if mode.kind == "auto":
            self.auto = AutoNav(self, self.mission, self.rules.auto_config())
            if self.armed and not self.landed and self._truth is not None:
                self.auto.start(self._truth)
        elif self.mission.state == M.STATE_ACTIVE:
            self.mission.state = M.STATE_NOT_STARTED if self.mission.items else M.STATE_NO_MISSION
        if mode.kind == "takeoff" and self.armed:
            self.start_takeoff(self.rules.auto_takeoff_alt(math.nan))
        self.text(P.SEV_INFO, f"Mode {mode.name}{(' (' + reason + ')') if reason else ''}")

    def _disarm(self, why: str) -> None:
        if not self.armed:
            return
        self.armed = False
        self._takeoff_alt = None
        self._landed_since = None
        self.alt_ctl.reset()
        self.vel_ctl.reset()
        self.vel_ctl_y.reset()
        self.att_ctl.reset()
        self.text(P.SEV_INFO, f"Disarming motors ({why})" if why else "Disarming motors")

    def start_takeoff(self, rel_alt: float) -> None:
        tr = self._truth
        alt = tr.alt if tr is not None else self.home_alt
        self._takeoff_alt = self.home_alt + rel_alt
        self._alt_ref, self._alt_ref_v = alt, 0.0
        self.hold_x = tr.x if tr is not None else self.home_x
        self.hold_y = tr.y if tr is not None else 0.0
        self.hold_alt = self._takeoff_alt
        self.target = None
        self._att = None

    def start_in_air(self, t: float, truth) -> None:
        """Boot already flying (the thesis's initial state): armed, in the flavor's guided mode (ArduPilot
        GUIDED, PX4 OFFBOARD), cruising at the vehicle's ``vx`` at its altitude until the first setpoint.

        PX4 cannot really boot in OFFBOARD; here its offboard-loss clock starts at boot, as if a companion
        had been streaming before: it must stream within COM_OF_LOSS_T or the failsafe fires as usual.
        """
        self.t = t
        self._truth = truth
        self.armed, self.landed, self.crashed = True, False, False
        self.mode = self.flavor.mode(self.rules.guided_mode)
        self.hold_x, self.hold_y, self.hold_alt = truth.x, truth.y, truth.alt
        self.yaw_target = truth.yaw
        self._alt_ref, self._alt_ref_v = truth.alt, 0.0
        self._landed_since = None
        self.target = self.rules.airborne_target(t, truth)
        self.target_t = t
        self.alt_ctl.reset()
        self.vel_ctl.reset()
        self.vel_ctl_y.reset()
        self.text(
            P.SEV_INFO, f"Started in the air in {self.mode.name}: {truth.alt:.1f} m, {truth.vx:.1f} m/s"
        )

    def boot_after_reset(self, t: float, truth, was_armed: bool, mode_name: str, landed: bool) -> None:
        """This boot follows a reset in flight (``sitl.autopilot.reboot``). A flavor that restores the armed
        state (ArduPilot's watchdog boot) comes back armed in ``mode_name``, holding where it can stop (no
        target: GUIDED without a setpoint holds); otherwise the boot is a normal one (disarmed)."""
        self.t = t
        self._truth = truth
        self.landed = landed
        self.yaw_target = truth.yaw  # a new boot holds the yaw it finds
        # a new boot's loops start from nothing; the attitude loop from the rate it finds (its rate target is
        # the angle error's, AttitudeController.boot: it does not keep the offset the gap left)
        for ctl in (self.alt_ctl, self.vel_ctl, self.vel_ctl_y):
            ctl.reset()
        self.att_ctl.boot(truth.pitch_rate)
        if not (was_armed and self.rules.restores_armed_after_reset):
            self.text(P.SEV_WARNING, "Rebooted in flight: disarmed" if not landed else "Rebooted")
            return
        self.armed, self.crashed = True, False
        self.mode = self.flavor.mode(mode_name)
        self._landed_since = None if not landed else t
        self.hold_here()
        self.text(P.SEV_WARNING, f"Watchdog reset: armed, {mode_name} restored")

    # ---------------------------------------------------------------- incoming (SI)
    def handle_command(self, t: float, command: int, p: tuple, src: tuple[int, int]) -> None:
        self.t = t
        self.stats["commands"] += 1
        if command == P.CMD_ARM_DISARM:
            self._cmd_arm(p, src)
        elif command == P.CMD_NAV_TAKEOFF:
            self.rules.takeoff(p, src)
        elif command == P.CMD_DO_SET_MODE:
            self.set_mode_request(self.rules.custom_mode(p), src, P.CMD_DO_SET_MODE)
        elif command == P.CMD_NAV_LAND:
            self._request_mode(self.rules.land_mode, command, src)
        elif command == P.CMD_NAV_RTL:
            self._request_mode(self.rules.rtl_mode, command, src)
        elif command == P.CMD_SET_MESSAGE_INTERVAL:
            mid, interval = int(p[0]), p[1]
            if mid in REQUESTABLE or mid in self.streams.defaults:
                self.streams.set_interval(mid, interval)
                self.ack(command, P.ACCEPTED, src)
            else:  # a message this autopilot has no stream for
                text, result = self.rules.unknown_interval
                if text:
                    self.text(P.SEV_INFO, text.format(mid=mid))
                self.ack(command, result, src)
        elif command == P.CMD_GET_MESSAGE_INTERVAL:
            self.ack(command, P.ACCEPTED, src)
            self.outbox.append(MessageInterval(int(p[0]), self.streams.interval_us(int(p[0]))))
        elif command == P.CMD_REQUEST_MESSAGE:
            mid = int(p[0])
            if mid in REQUESTABLE:
                self.ack(command, P.ACCEPTED, src)
                self.outbox.append(SendMessage(mid))
            else:
                self.ack(command, P.UNSUPPORTED, src)
        elif command == P.CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.ack(command, P.ACCEPTED, src)
            self.outbox.append(SendMessage(P.MSG_AUTOPILOT_VERSION))
        elif command == P.CMD_MISSION_START:
            self._cmd_mission_start(p, src)
        elif command == P.CMD_DO_SET_MISSION_CURRENT:
            ok = self.mission.set_current(int(p[0]))
            self.ack(command, P.ACCEPTED if ok else P.DENIED, src)
            if ok and self.auto is not None and self.auto.started and self._truth is not None:
                self.auto.start(self._truth)
        elif command == P.CMD_GET_HOME_POSITION:
            self.ack(command, P.ACCEPTED, src)
            self.outbox.append(SendMessage(P.MSG_HOME_POSITION))
        else:
            log.info("unsupported command %d", command)
            self.ack(command, P.UNSUPPORTED, src)

    def _cmd_mission_start(self, p: tuple, src) -> None:
        """MAV_CMD_MISSION_START: the flavor's rule (ArduCopter: armed in AUTO; PX4: switches to
        AUTO.MISSION), then the mission from its current item (param1 > 0: from that item)."""
        refusal = self.rules.mission_start_refusal()
        if refusal:
            text, result = refusal
            if text:
                self.text(P.SEV_WARNING, text)
            self.ack(P.CMD_MISSION_START, result, src)
            return
        first = int(p[0])
        if first > 0:
            self.mission.set_current(first)
        auto = self.flavor.mode(self.rules.auto_mode)
        if self.mode is not auto:
            self.set_mode(auto, "mission start")
        self.ack(P.CMD_MISSION_START, P.ACCEPTED, src)
        if self.armed and self._truth is not None:
            self.start_mission(self._truth)

    def handle_set_current(self, seq: int) -> None:
        """MISSION_SET_CURRENT: the current item; AUTO flying goes there now."""
        ok = self.mission.set_current(seq)
        if ok and self.auto is not None and self.auto.started and self._truth is not None:
            self.auto.start(self._truth)

    def _cmd_arm(self, p: tuple, src) -> None:
        arm = p[0] >= 0.5
        force = abs(p[1] - P.ARM_FORCE_MAGIC) < 0.5
        rules = self.rules
        cmd = P.CMD_ARM_DISARM
        if not arm:
            if not self.armed:
                self.ack(cmd, P.ACCEPTED, src)
                return
            if not self.landed and not force:
                text, result = rules.disarm_refused
                self.text(P.SEV_WARNING, text)
                self.ack(cmd, result, src)
                return
            self._disarm("command")
            self.ack(cmd, P.ACCEPTED, src)
            return
        if self.armed:
            self.ack(cmd, P.ACCEPTED, src)
            return
        refusal = None if force else rules.arm_refusal()
        if refusal:
            self.text(P.SEV_CRITICAL, refusal)
            self.ack(cmd, rules.arm_refused_result, src)
            return
        self.armed = True
        self.crashed = False
        tr = self._truth
        if tr is not None:
            self.home_x = tr.x
            self.home_y = tr.y
            self.home_alt = tr.alt
        self.hold_here()
        self._landed_since = self.t
        self.alt_ctl.reset()
        self.vel_ctl.reset()
        self.vel_ctl_y.reset()
        self.text(P.SEV_INFO, rules.armed_text)
        self.ack(cmd, P.ACCEPTED, src)
        if self.mode.kind == "takeoff":
            self.start_takeoff(rules.auto_takeoff_alt(math.nan))
        if self.mode.kind == "auto" and rules.auto_starts_on_arm and tr is not None:
            self.start_mission(tr)

    def _request_mode(self, name: str, command: int, src) -> None:
        self.set_mode_request(self.flavor.mode(name).custom_mode, src, command)

    def set_mode_request(self, custom_mode: int, src, command: int = P.CMD_DO_SET_MODE) -> None:
        """DO_SET_MODE / SET_MODE. PX4 answers twice: the receiver's ACCEPTED, then the commander's."""
        if self.rules.acks_mode_twice:
            self.ack(command, P.ACCEPTED, src)
        mode = self.flavor.mode_by_number(custom_mode)
        refusal = self.rules.mode_refusal(custom_mode, mode)
        if refusal:
            text, result = refusal
            self.text(self.rules.mode_refusal_severity, text)
            self.ack(command, result, src)
            return
        self.failsafe = False
        self.set_mode(mode)
        self.ack(command, P.ACCEPTED, src)

    def _outside_guided(self) -> bool:
        """A setpoint arrived outside the guided mode: count it if the flavor rejects it."""
        if self.mode.kind == self.rules.guided_kind:
            return False
        if self.rules.rejects_setpoints_outside_guided:
            self.stats["setpoints_ignored"] += 1
        return True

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
        accel: tuple[float, float, float] = (0.0, 0.0, 0.0),
        yaw: float = math.nan,
    ) -> None:
        """SET_POSITION_TARGET_LOCAL_NED in SI (alt up, vz up; ``accel`` afx, afy, afz NED m/s^2; ``yaw``
        rad). Frames 1, 7, 8, 9 (read as LOCAL_NED, no body rotation). Acceleration only takes part in the
        flavor's validity rules."""
        self.t = t
        rules = self.rules
        rules.note_setpoint(t)
        tr = self._truth
        if self._outside_guided():
            return
        if frame in rules.relative_frames and tr is not None:
            x, y, alt = x + tr.x, y + tr.y, alt + tr.alt
        elif frame not in SUPPORTED_FRAMES:
            self.stats["setpoints_ignored"] += 1
            log.info("position target in unsupported frame %d", frame)
            if not rules.bad_frame_stops:
                return
            type_mask = P.PT_IGNORE_ALL  # ArduCopter: "input is not valid so stop"
        target = rules.interpret_position_target(
            type_mask, x, vx, alt, vz_up, y=y, vy=vy, accel=accel, yaw=yaw
        )
        self.stats["setpoints"] += 1
        if target.kind == "invalid":
            self.stats["invalid_setpoints"] += 1
        self._takeoff_alt = None
        self._att = None
        self.guided_timed_out = False
        prev = self.target
        was_stopped = prev is None or prev.kind in ("stop", "accel")
        if target.kind in ("stop", "accel") and (prev is None or not was_stopped):
            self.hold_here()
        climb_only = target.kind == "vel" or (target.kind == "axes" and target.alt is None)
        if climb_only and (was_stopped or prev.alt is not None):
            # a climb-rate target starts integrating from where the vehicle is
            self._alt_ref = tr.alt if tr is not None else self.hold_alt
        elif not climb_only and target.alt is not None and (prev is None or prev.alt is None):
            # a position target is approached from where the vehicle is (the reference moves toward it)
            self._alt_ref = tr.alt if tr is not None else self.hold_alt
            self._alt_ref_v = tr.vz_up if tr is not None else 0.0
        if (
            target.kind == "axes"
            and target.x is None
            and target.vx is None
            and tr is not None
            and (self.target is None or self.target.x is not None or self.target.vx is not None)
        ):
            self.hold_x, self.hold_y = tr.x, tr.y
        if target.yaw is not None:
            self.yaw_target = target.yaw
        self.target = target
        self.target_t = t

    def handle_attitude_target(self, t: float, type_mask: int, q: tuple, thrust: float) -> bool:
        """SET_ATTITUDE_TARGET; returns False when rejected."""
        self.t = t
        rules = self.rules
        rules.note_setpoint(t)
        if self._outside_guided():
            return not rules.rejects_setpoints_outside_guided
        w, qx, qy, qz = q
        norm = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
        if (
            type_mask & P.AT_THROTTLE_IGNORE
            or (type_mask & P.AT_ATTITUDE_IGNORE and rules.attitude_required)
            or abs(norm - 1.0) > QUATERNION_TOL
            or not math.isfinite(thrust)
        ):
            self.stats["setpoints_ignored"] += 1
            return False
        sinp = 2.0 * (w * qy - qz * qx)
        pitch = math.asin(max(-1.0, min(1.0, sinp)))
        tilt = self.preset.tilt_max_rad
        pitch = max(-tilt, min(tilt, pitch))
        # roll and yaw of the ZYX reading (as both autopilots take the quaternion); exactly 0 for a target
        # without them (the planar model's)
        roll = math.atan2(2.0 * (w * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        roll = max(-tilt, min(tilt, roll))
        self.yaw_target = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        if self._att is None and self._truth is not None:
            self._alt_ref = self._truth.alt
        thrust = min(max(thrust, 0.0), 1.0) if self.cfg.attitude_thrust_clamp else thrust
        if self.attitude_frozen:  # the fault: the attitude flown stays what it was (level if none yet)
            pitch, roll = (
                (self.pitch_cmd, self.roll_cmd) if self._att is None else (self._att[0], self._att[2])
            )
        self._att = (pitch, thrust, roll)
        self._att_t = t
        self._takeoff_alt = None
        self.target = None
        self.guided_timed_out = False
        self.stats["setpoints"] += 1
        return True

    def handle_data_stream(self, stream_id: int, rate_hz: int, start_stop: int) -> None:
        """REQUEST_DATA_STREAM: start (1) a stream group at ``rate_hz`` or stop it (0); no answer is sent."""
        if not self.rules.data_streams or start_stop not in (0, 1):
            return
        if not self.streams.set_data_stream(stream_id, float(rate_hz) if start_stop == 1 else 0.0):
            log.info("unknown data stream %d", stream_id)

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
        self.text(P.SEV_CRITICAL, "Crash: Disarming")
        self._disarm("crash")

    # ---------------------------------------------------------------- the loops (physics rate)
    def update(self, t: float, dt: float, truth, landed: bool) -> tuple[float, float]:
        """Guidance, position/velocity and altitude loops, once per control period ``dt`` (the thesis runs its
        PID at 0.01 s): returns (thrust N, pitch command rad), held until the next period; ``attitude()``
        then tracks the pitch command at the physics rate."""
        self.t = t
        self._truth = truth
        self.landed = landed
        self.mission.update(t)
        every = self.rules.timesync_request_s
        if every > 0 and t - self._timesync_t > every:
            self._timesync_t = t
            self.outbox.append(TimesyncOut(0, int(t * 1e9)))
        if not self.armed:
            self.thrust_cmd = 0.0
            return 0.0, 0.0
        self._timeouts(t)
        if not self.armed:
            self.thrust_cmd = 0.0
            return 0.0, 0.0
        p = self.preset
        fv = self.flavor
        kind = self.mode.kind
        if kind == "auto" and self.auto is not None:
            self.auto.sense(t, dt, truth)
        pitch_cmd = None  # rad; None = from the velocity loop
        roll_cmd = 0.0  # rad: an attitude target's, or the east velocity loop's
        thrust_direct = None  # N; None = from the altitude loop
        climb_ff = 0.0
        self._accel_ff = 0.0  # m/s^2, set by alt_toward while it shapes a gap
        x_t = self.hold_x
        vx_ff = 0.0
        alt_t = self.hold_alt
        if kind == "stabilize":
            # No RC in the SITL: throttle at minimum, level.
            thrust_direct, pitch_cmd = p.thrust_min_n, 0.0
        elif kind == "althold":
            pitch_cmd = 0.0
        elif self._takeoff_alt is not None:
            # the take-off altitude as a position target: accelerated and braked at the flavor's vertical
            # acceleration, at most the take-off speed (ArduCopter's take-off is a pos_control target at
            # WPNAV_SPEED_UP / WPNAV_ACCEL_Z; measured 10.9 s to 19.5 m on ArduCopter 4.7 SITL)
            alt_t, climb_ff = self.alt_toward(dt, self._takeoff_alt, 0.0, max_up=fv.takeoff_speed_mps)
            if truth.alt >= self._takeoff_alt - TAKEOFF_DONE_M:
                self.hold_alt = alt_t = self._takeoff_alt
                self._takeoff_alt = None
                self.text(P.SEV_INFO, "Takeoff complete")
                if kind == "takeoff":
                    self.set_mode(fv.mode("AUTO.LOITER"), "takeoff complete")
        elif kind == self.rules.guided_kind:
            if self._att is not None:
                pitch_cmd, thrust01, roll_cmd = self._thrust_first(*self._att, truth.yaw)
                if self.rules.thrust_is_normalised():
                    thrust_direct = thrust01 * p.thrust_max_n * self.rules.thrust_boost(truth)
                else:
                    climb_ff = self.rules.thrust_climb_rate(thrust01)
                    self._alt_ref += climb_ff * dt
                    alt_t = self._alt_ref
            elif self.target is not None:
                x_t, vx_ff, alt_t, climb_ff = self.rules.track(t, dt, truth)
        elif kind == "auto" and self.auto is not None:
            x_t, vx_ff, y_a, vy_a, alt_t, climb_ff = self.auto.track(t, dt, truth)
            self._auto_y = (y_a, vy_a)
        elif kind == "land":
            x_t, alt_t, climb_ff = self._land_ref(dt, truth)
        elif kind == "rtl":
            x_t, vx_ff, alt_t, climb_ff = self._rtl_ref(dt, truth)
        elif kind == "hold" and (pilot_climb := self.rules.hold_climb_rate()):
            # a hold that flies the throttle stick, at the pilot's rate (its own limits: PILOT_SPEED_UP/DN)
            self._alt_ref += pilot_climb * dt
            self._alt_ref_v = pilot_climb
            alt_t = self.hold_alt = self._alt_ref
            climb_ff = pilot_climb
        # "hold": the defaults (hold point)

        if landed and thrust_direct is None and alt_t <= truth.alt + GROUND_IDLE_M and climb_ff <= 0.0:
            # Ground idle: nothing asks to climb, so do not push against the ground or wind up.
            self.alt_ctl.reset()
            self.vel_ctl.reset()
            self.vel_ctl_y.reset()
            self.att_ctl.reset_integrator()
            thrust_direct, pitch_cmd, roll_cmd = p.thrust_min_n, 0.0, 0.0
        if pitch_cmd is None:
            vx_cmd = (
                vx_ff if x_t is None else vx_ff + sqrt_controller(x_t - truth.x, fv.pos_p, self._accel_max)
            )
            ms = fv.max_speed_mps
            vx_cmd = ms if vx_cmd > ms else -ms if vx_cmd < -ms else vx_cmd
            vx_cmd = self._shaped(0, t, dt, vx_cmd, truth.vx)
            pitch_cmd = self.vel_ctl.update(dt, vx_cmd, truth.vx)
            guided = kind == self.rules.guided_kind and self.target is not None and self._takeoff_alt is None
            if guided:
                y_t, vy_ff = self.rules.track_lateral(t)
            elif kind == "auto" and self.auto is not None and self._takeoff_alt is None:
                y_t, vy_ff = self._auto_y
            else:
                y_t, vy_ff = self.hold_y, 0.0
            pitch_cmd, roll_cmd = self._tilt(dt, pitch_cmd, y_t, vy_ff, truth)
        if thrust_direct is None:
            u = self.alt_ctl.update(dt, alt_t, climb_ff, truth.alt, truth.vz_up, self._accel_ff)
        else:
            u = thrust_direct
        self.thrust_cmd = u
        self.pitch_cmd = pitch_cmd
        self.roll_cmd = roll_cmd
        return u, pitch_cmd

    def _shaped(self, axis: int, t: float, dt: float, v_cmd: float, v: float) -> float:
        """6-DOF physics: the velocity demand on ``axis`` (0 north, 1 east) moved toward ``v_cmd`` at most at
        the braking acceleration the position loop plans with, as ArduCopter's AC_PosControl shapes its
        input (``input_vel_accel``, limited to the maximum acceleration) and PX4 limits its acceleration
        setpoint (MPC_ACC_HOR): a step in the target (7 m/s to a stop) is a ramp the vehicle flies within its
        tilt limit, not a full-tilt pitch step (which, with a 20 deg roll in a 10 m/s crosswind, pitched the
        emulated vehicle to 84 deg and flipped it). A demand not updated in the last period starts from the
        vehicle's velocity. The planar model (the thesis flights) is not shaped."""
        if not self.cfg.six_dof:
            return v_cmd
        last = self._v_dem[axis]
        prev = v if last is None or t - last[0] > 2.5 * dt else last[1]
        step = self._accel_max * dt
        out = min(max(v_cmd, prev - step), prev + step)
        self._v_dem[axis] = (t, out)
        return out

    def _thrust_first(self, pitch: float, thrust01: float, roll: float, yaw: float) -> tuple:
        """An attitude target's (pitch, thrust, roll) as flown at the vehicle's ``yaw``: both autopilots turn
        the thrust vector first and the heading after (ArduPilot's AC_AttitudeControl corrects the thrust
        vector before the heading; PX4's attitude controller weights yaw by MC_YAW_WEIGHT), so while the
        vehicle still turns toward the target's yaw, the tilt it flies is the target's thrust direction seen
        from its present heading: with ``d = yaw - target yaw``, ``theta = cos(d) pitch - sin(d) roll``,
        ``phi = sin(d) pitch + cos(d) roll`` (small angles, the rotation ``_tilt`` uses)."""
        d = math.remainder(yaw - self.yaw_target, math.tau)
        if d == 0.0:
            return pitch, thrust01, roll
        c, s = math.cos(d), math.sin(d)
        return c * pitch - s * roll, thrust01, s * pitch + c * roll

    def _tilt(self, dt: float, pitch_n: float, y_t: float | None, vy_ff: float, truth) -> tuple[float, float]:
        """The velocity loops' tilt in the body frame: (pitch, roll) rad. ``pitch_n`` is the north loop's
        pitch (``xddot = -g pitch_n`` at yaw 0); the east loop (the same PID on ``y_t``, ``vy_ff``) gives
        ``pitch_e`` (``yddot = -g pitch_e``), and the pair, bounded to the tilt limit as a vector, is turned
        by the yaw: with ``xddot = -g (cos(psi) theta + sin(psi) phi)``, ``yddot = -g (sin(psi) theta -
        cos(psi) phi)`` (small angles, ``sitl.dynamics.full``), ``theta = c pitch_n + s pitch_e`` and
        ``phi = s pitch_n - c pitch_e``. The planar model (no east axis, no yaw) gets ``(pitch_n, 0)``."""
        if not self.cfg.six_dof:
            return pitch_n, 0.0
        fv = self.flavor
        vy_cmd = vy_ff if y_t is None else vy_ff + sqrt_controller(y_t - truth.y, fv.pos_p, self._accel_max)
        vy_cmd = min(max(vy_cmd, -fv.max_speed_mps), fv.max_speed_mps)
        vy_cmd = self._shaped(1, self.t, dt, vy_cmd, truth.vy)
        pitch_e = self.vel_ctl_y.update(dt, vy_cmd, truth.vy)
        tilt = self.preset.tilt_max_rad
        norm = math.hypot(pitch_n, pitch_e)
        if norm > tilt:
            pitch_n, pitch_e = pitch_n * tilt / norm, pitch_e * tilt / norm
        c, s = math.cos(truth.yaw), math.sin(truth.yaw)
        return c * pitch_n + s * pitch_e, s * pitch_n - c * pitch_e

    def attitude(self, dt: float, truth) -> tuple[float, float, float]:
        """Attitude loop at the physics rate on the latest commands: (tau_roll, tau_pitch, tau_yaw). Roll
        (6-DOF physics) is held by a PD damper on the roll command, yaw as the YAW_* constants say."""
        if not self.armed:
            return 0.0, 0.0, 0.0
        tau_p = self.att_ctl.update(dt, self.pitch_cmd, truth.pitch, truth.pitch_rate)
        if (
            truth.roll == 0.0
            and truth.roll_rate == 0.0
            and truth.yaw == 0.0
            and truth.yaw_rate == 0.0
            and self.roll_cmd == 0.0
            and self.yaw_target == 0.0
        ):
            return 0.0, tau_p, 0.0  # planar model: nothing to level
        p, tau_max, accel = self.preset, self.preset.torque_max_nm, self._yaw_accel
        yaw_err = math.remainder(self.yaw_target - truth.yaw, math.tau)
        rate = sqrt_controller(yaw_err, YAW_ANGLE_P, accel)
        rate = min(max(rate, -YAW_SLEW_RAD_S), YAW_SLEW_RAD_S)
        prev = self._yaw_rate_dem
        rate = self._yaw_rate_dem = min(max(rate, prev - accel * dt), prev + accel * dt)
        # the Euler yaw rate (sitl.dynamics.full: roll and pitch rates move the yaw too while tilted)
        sph, cph = math.sin(truth.roll), math.cos(truth.roll)
        yaw_rate = (truth.pitch_rate * sph + truth.yaw_rate * cph) / math.cos(truth.pitch)
        tau_y = min(max(p.izz * YAW_RATE_BW * (rate - yaw_rate), -tau_max), tau_max)
        return self.roll_hold.update(self.roll_cmd, truth.roll, truth.roll_rate), tau_p, tau_y

    def alt_climb(self, dt: float, vz_up: float) -> tuple[float, float]:
        """A climb-rate target: the reference integrates it, limited to the flavor's climb/descent speeds."""
        fv = self.flavor
        v = min(max(vz_up, -fv.max_descent_mps), fv.max_climb_mps)
        self._alt_ref += v * dt
        self._alt_ref_v = v
        return self._alt_ref, v

    def alt_toward(
        self, dt: float, alt_target: float, vz_ff: float, max_up: float | None = None
    ) -> tuple[float, float]:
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
        up = fv.max_climb_mps if max_up is None else min(max_up, fv.max_climb_mps)
        e = alt_target - (self._alt_ref + vz_ff * dt)  # what the feed-forward alone would leave
        ae = abs(e)
        corr = min(ae / dt, math.sqrt(2.0 * a * ae))
        v = vz_ff + (corr if e >= 0.0 else -corr)
        if ae > ALT_SYNC_M:  # closing a gap: the reference also accelerates at most at the braking rate
            v0 = self._alt_ref_v
            v = min(max(v, v0 - a * dt), v0 + a * dt)
            v = min(max(v, -fv.max_descent_mps), up)
            self._accel_ff = (v - v0) / dt  # so the PID does not lag the shaped reference and overshoot
        else:
            v = min(max(v, -fv.max_descent_mps), up)
        self._alt_ref += v * dt
        self._alt_ref_v = v
        return self._alt_ref, v

    def _land_ref(self, dt: float, truth) -> tuple:
        v = self.flavor.land_speed_mps
        self._alt_ref = max(min(self._alt_ref, truth.alt + 1.0) - v * dt, truth.alt - 2.0)
        return self.hold_x, self._alt_ref, -v

    def _rtl_ref(self, dt: float, truth) -> tuple:
        fv = self.flavor
        rtl_alt = max(self.home_alt + self.rules.rtl_alt_rel(), self.hold_alt)
        if self._rtl_phase == "climb":
            self._alt_ref = min(self._alt_ref + fv.max_climb_mps * dt, rtl_alt)
            if truth.alt >= rtl_alt - RTL_AT_ALT_M:
                self._rtl_phase = "return"
                self._x_ref = truth.x
            return self.hold_x, 0.0, self._alt_ref, fv.max_climb_mps if self._alt_ref < rtl_alt else 0.0
        if self._rtl_phase == "return":
            d = self.home_x - self._x_ref
            step = fv.return_speed_mps * dt
            self._x_ref = self.home_x if abs(d) <= step else self._x_ref + math.copysign(step, d)
            if abs(truth.x - self.home_x) < RTL_AT_HOME_M and abs(truth.vx) < RTL_AT_HOME_MPS:
                self._rtl_phase = "land"
                self.hold_x = self.home_x
                self._alt_ref = truth.alt
            vff = 0.0 if self._x_ref == self.home_x else math.copysign(fv.return_speed_mps, d)
            return self._x_ref, vff, self._alt_ref, 0.0
        x_t, alt_t, climb = self._land_ref(dt, truth)
        return x_t, 0.0, alt_t, climb

    def _timeouts(self, t: float) -> None:
        rules = self.rules
        # landing complete / auto-disarm
        if self.landed:
            if self._landed_since is None:
                self._landed_since = t
            landing = self.mode.kind == "land" or self._rtl_phase == "land" or self._auto_landing
            if landing and self._takeoff_alt is None and t - self._landed_since >= rules.land_disarm_delay():
                if self._auto_landing:
                    self.auto.on_landed()
                self.text(P.SEV_INFO, rules.land_complete_text)
                self._disarm("landed")
                return
            delay = rules.preflight_disarm_delay()
            if delay > 0 and self._takeoff_alt is None and t - self._landed_since >= delay:
                self._disarm("auto disarm")
                return
        else:
            self._landed_since = None
        rules.setpoint_timeouts(t)

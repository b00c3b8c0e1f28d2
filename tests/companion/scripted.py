"""A tiny scripted autopilot over a MAVLink mavfile: for link/app tests and examples, not physics.

It speaks enough of ArduPilot's or PX4's MAVLink dialect to exercise the companion's link
(docs/mavlink.md §4): heartbeat with flavor-specific custom_mode, COMMAND_ACK for
every COMMAND_LONG (PX4 >= 1.17: two ACKs for DO_SET_MODE), SET_MESSAGE_INTERVAL gating the
ATTITUDE / LOCAL_POSITION_NED / DISTANCE_SENSOR / EXTENDED_SYS_STATE streams, arming, NAV_TAKEOFF,
GUID_OPTIONS over the parameter protocol, and a first-order kinematic vehicle that tracks the
altitude/velocity setpoints (attitude targets are only recorded). The rangefinder is a ray march
over ``terrain(x)`` with a beam tilted ``tilt_deg`` forward from down.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from companion.link.encode import ARDUPILOT_MODES, PX4_MODES  # noqa: E402

mavlink = mavutil.mavlink


def thesis_calibration(flavor: str) -> dict[str, float]:
    """The calibration parameters of the thesis airframe (1 kg, 100 N, 0.2 rad, 5 / 3 m/s) as a
    ``flavor`` autopilot reports them."""
    hover = 9.81 / 100.0
    if flavor == "ardupilot":
        return {
            "MOT_THST_HOVER": hover,
            "ANGLE_MAX": 1146.0,
            "PILOT_SPEED_UP": 500.0,
            "PILOT_SPEED_DN": 300.0,
            "ATC_ANGLE_BOOST": 1.0,
        }
    return {"MPC_THR_HOVER": hover, "MPC_TILTMAX_AIR": math.degrees(0.2), "MPC_Z_VEL_MAX_UP": 5.0,
            "MPC_Z_VEL_MAX_DN": 3.0}  # fmt: skip


class ScriptedAutopilot:
    def __init__(
        self,
        mav,
        flavor: str = "ardupilot",
        terrain: Callable[[float], float] = lambda x: 0.0,
        tilt_deg: float = 45.0,
        max_range_m: float = 70.0,
        alt: float = 0.0,
        mode: str | None = None,
        armed: bool = False,
        guid_options: int = 0,
        guid_options_settable: bool = True,
        t0: float = 0.0,
        tau_s: float = 0.5,
        two_mode_acks: bool = True,
        arm_requires_prestream_s: float = 0.0,
        calibration: dict | None = None,
    ):
        """``calibration``: the hover/tilt/climb parameters served (None: the thesis airframe's own values,
        as the SITL reports its preset's; ``{}``: none, as an autopilot without them)."""
        self.mav = mav
        self.flavor = flavor
        self.terrain = terrain
        self.tilt = math.radians(tilt_deg)
        self.max_range_m = max_range_m
        self.t = t0
        self.x = self.y = 0.0
        self.alt = alt
        self.vx = self.vz_up = 0.0
        self.yaw = 0.0
        self.pitch = 0.0
        self.armed = armed
        self.mode = mode or ("STABILIZE" if flavor == "ardupilot" else "POSCTL")
        self.params = {"GUID_OPTIONS": float(guid_options), "GUID_TIMEOUT": 3.0}
        if flavor != "ardupilot":
            self.params = {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 0.0}
        self.params.update(thesis_calibration(flavor) if calibration is None else calibration)
        self.guid_options_settable = guid_options_settable
        self.tau_s = tau_s
        self.two_mode_acks = two_mode_acks
        self.intervals: dict[int, float] = {}  # msgid -> period s
        self._next_send: dict[int, float] = {}
        self._next_hb = t0
        self.target: dict | None = None  # last setpoint (alt, vx, climb)
        self.takeoff_alt: float | None = None
        self.received: list = []
        self.acks: list[tuple[int, int]] = []
        self.setpoints: list = []
        self.silent = False  # True: send nothing (link loss)
        self._last_sp_t: float | None = None
        self._stream_since: float | None = None

    # --- identity ------------------------------------------------------------------------------
    @property
    def custom_mode(self) -> int:
        if self.flavor == "ardupilot":
            return ARDUPILOT_MODES[self.mode]
        main, sub = PX4_MODES[self.mode]
        return (main << 16) | (sub << 24)

    def _mode_from(self, p2: float, p3: float) -> str | None:
        if self.flavor == "ardupilot":
            for name, num in ARDUPILOT_MODES.items():
                if num == int(p2):
                    return name
            return None
        for name, (m, s) in PX4_MODES.items():
            if m == int(p2) and s == int(p3):
                return name
        return None

    # --- the loop --------------------------------------------------------------------------------
    def step(self, dt: float = 0.01) -> None:
        """Read the companion's messages, advance ``dt`` of autopilot time, send what is due."""
        self._read()
        self._physics(dt)
        self.t += dt
        if self.silent:
            return
        if self.t >= self._next_hb - 1e-9:
            self._next_hb += 1.0
            self._heartbeat()
        for msgid, period in self.intervals.items():
            if self.t >= self._next_send.get(msgid, 0.0) - 1e-9:
                self._next_send[msgid] = self.t + period
                self._stream(msgid)

    def _read(self) -> None:
        while True:
            msg = self.mav.recv_msg()
            if msg is None:
                return
            if msg.get_type() == "BAD_DATA":
                continue
            self.received.append(msg)
            h = getattr(self, "_on_" + msg.get_type().lower(), None)
            if h is not None:
                h(msg)

    def _physics(self, dt: float) -> None:
        if not self.armed:
            return
        want_alt, want_vx = self.alt, 0.0
        if self.takeoff_alt is not None:
            want_alt = self.takeoff_alt
        if self.target is not None and self._accepts_setpoints():
            want_alt, want_vx = self.target["alt"], self.target["vx"]
        vz = max(min((want_alt - self.alt) / self.tau_s, 5.0), -3.0)
        self.vz_up = vz
        self.vx += (want_vx - self.vx) * min(dt / self.tau_s, 1.0)
        self.alt += vz * dt
        self.x += self.vx * dt

    def _accepts_setpoints(self) -> bool:
        return self.mode in ("GUIDED", "OFFBOARD")

    # --- outbound --------------------------------------------------------------------------------
    def _ms(self) -> int:
        return int(round(self.t * 1000))

    def _heartbeat(self) -> None:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
        )
        autopilot = (
            mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA if self.flavor == "ardupilot" else mavlink.MAV_AUTOPILOT_PX4
        )
        self.mav.mav.heartbeat_send(
            mavlink.MAV_TYPE_QUADROTOR,
            autopilot,
            base,
            self.custom_mode,
            mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY,
        )

    def range_m(self) -> float | None:
        """Ray march along the tilted beam (pitch ignored: the scripted vehicle stays level)."""
        dx, dz = math.sin(self.tilt), -math.cos(self.tilt)
        r = 0.0
        while r < self.max_range_m:
            r += 0.05
            if self.alt + dz * r <= self.terrain(self.x + dx * r):
                return r
        return None

    def _stream(self, msgid: int) -> None:
        m = self.mav.mav
        if msgid == mavlink.MAVLINK_MSG_ID_ATTITUDE:
            m.attitude_send(self._ms(), 0.0, self.pitch, self.yaw, 0.0, 0.0, 0.0)
        elif msgid == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            m.local_position_ned_send(self._ms(), self.x, self.y, -self.alt, self.vx, 0.0, -self.vz_up)
        elif msgid == mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR:
            r = self.range_m()
            maxcm = int(self.max_range_m * 100)
            cur = maxcm + 1 if r is None else int(round(r * 100))
            b = -(math.pi / 2 - self.tilt)
            q = [math.cos(b / 2), 0.0, math.sin(b / 2), 0.0]
            m.distance_sensor_send(
                self._ms(), 20, maxcm, cur, 0, 0, 100, 255, 0.0, 0.0, q, 1 if r is None else 100
            )
        elif msgid == mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            landed = 2 if (self.armed and self.alt > 0.5) else 1
            m.extended_sys_state_send(0, landed)

    def _ack(self, command: int, result: int) -> None:
        self.acks.append((command, result))
        self.mav.mav.command_ack_send(command, result)

    # --- inbound handlers ------------------------------------------------------------------------
    def _on_command_long(self, msg) -> None:
        c = msg.command
        if c == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            msgid, us = int(msg.param1), msg.param2
            if us < 0:
                self.intervals.pop(msgid, None)
            else:
                self.intervals[msgid] = (us / 1e6) if us > 0 else 0.1
            self._ack(c, mavlink.MAV_RESULT_ACCEPTED)
        elif c == mavlink.MAV_CMD_DO_SET_MODE:
            mode = self._mode_from(msg.param2, msg.param3)
            if mode is None:
                self._ack(c, mavlink.MAV_RESULT_DENIED)
                return
            if self.flavor == "px4" and self.two_mode_acks:
                self._ack(c, mavlink.MAV_RESULT_ACCEPTED)  # the MAVLink receiver's immediate ACK
            if mode == "OFFBOARD" and not self._streamed(0.3):
                self._ack(c, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
                return
            self.mode = mode
            self._ack(c, mavlink.MAV_RESULT_ACCEPTED)
        elif c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if (
                msg.param1 > 0.5
                and self.flavor == "px4"
                and self.mode == "OFFBOARD"
                and not self._streamed(0.5)
            ):
                self._ack(c, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)
                return
            self.armed = msg.param1 > 0.5
            self._ack(c, mavlink.MAV_RESULT_ACCEPTED)
        elif c == mavlink.MAV_CMD_NAV_TAKEOFF:
            if not self.armed or self.mode != "GUIDED":
                self._ack(c, mavlink.MAV_RESULT_FAILED)
                return
            self.takeoff_alt = msg.param7
            self._ack(c, mavlink.MAV_RESULT_ACCEPTED)
        else:
            self._ack(c, mavlink.MAV_RESULT_UNSUPPORTED)

    def _streamed(self, span_s: float) -> bool:
        return (
            self._stream_since is not None
            and self._last_sp_t is not None
            and (self._last_sp_t - self._stream_since >= span_s and self.t - self._last_sp_t < 0.5)
        )

    def _param_value(self, name: str) -> None:
        self.mav.mav.param_value_send(name.encode(), self.params[name], mavlink.MAV_PARAM_TYPE_INT32, 1, 0)

    def _on_param_request_read(self, msg) -> None:
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id.decode()
        if name in self.params:
            self._param_value(name)

    def _on_param_set(self, msg) -> None:
        name = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id.decode()
        if name in self.params:
            if self.guid_options_settable or name != "GUID_OPTIONS":
                self.params[name] = msg.param_value
            self._param_value(name)

    def _note_setpoint(self) -> None:
        if self._last_sp_t is None or self.t - self._last_sp_t > 0.5:
            self._stream_since = self.t
        self._last_sp_t = self.t

    def _on_set_position_target_local_ned(self, msg) -> None:
        self.setpoints.append(msg)
        self._note_setpoint()
        self.target = {"alt": -msg.z, "vx": msg.vx if not msg.type_mask & 8 else 0.0}
        if self._accepts_setpoints():
            self.takeoff_alt = None

    def _on_set_attitude_target(self, msg) -> None:
        self.setpoints.append(msg)
        self._note_setpoint()

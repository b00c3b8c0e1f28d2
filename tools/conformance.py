"""Conformance report: one scripted ground-station session against the real autopilots and our flavors.

``python -m tools.conformance`` starts each target -- real ArduCopter 4.7 SITL, the project's ArduPilot
flavor, real PX4 1.17 SIH, the project's PX4 flavor --, runs :func:`session` against its MAVLink link (the
same code for all four; it branches only on the autopilot family the HEARTBEAT names) and writes
``docs/conformance.md`` with every check side by side, each flavor's answer marked as matching its real
autopilot or not, and the reason for each difference that stays (:data:`REASONS`). The raw results go to
``docs/conformance.json`` next to it; ``--targets`` runs only some and keeps the others' recorded results,
``--render`` rewrites the report from the JSON without running anything.

The real autopilots come from :mod:`tools.realsitl` (``$TERRAIN_REALSITL_DIR``); without them only the
flavors run. Time is the autopilot's own (``time_boot_ms`` of its messages), so a target run faster than
real time (ArduCopter ``--speedup``, ``sitl --speedup``) answers the same.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import math
import os
import re
import signal
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")  # DISTANCE_SENSOR's quaternion and signal_quality are v2 extensions

from pymavlink import mavutil  # noqa: E402

from companion.control.calibration import PARAMS as CAL_PARAMS  # noqa: E402
from companion.link.encode import GUID_OPTIONS_THRUST_BIT  # noqa: E402
from companion.mission import HOLD_PARAMS  # noqa: E402
from sitl.autopilot.streams import REQUESTABLE  # noqa: E402
from tools import realsitl  # noqa: E402

M = mavutil.mavlink
ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "docs" / "conformance.md"
EXIT_USAGE = 2

# target -> (family, real autopilot kind or None for our flavor)
TARGETS = {
    "arducopter": ("ardupilot", "arducopter"),
    "sitl-ardupilot": ("ardupilot", None),
    "px4": ("px4", "px4"),
    "sitl-px4": ("px4", None),
}
PAIRS = (("arducopter", "sitl-ardupilot"), ("px4", "sitl-px4"))  # (real, ours)
INSTANCES = {"arducopter": 17, "px4": 18}  # this report's reserved real-SITL instances
# our flavors' links: the ports of the real instances not used here (ArduCopter 18, PX4 17)
SITL_LINKS = {
    "sitl-ardupilot": ("tcpin:127.0.0.1:5940", "tcp:127.0.0.1:5940"),
    "sitl-px4": ("udpout:127.0.0.1:14557", "udpin:127.0.0.1:14557"),
}
SPEED = {"arducopter": 5.0, "px4": 1.0, "sitl-ardupilot": 5.0, "sitl-px4": 5.0}
# our flavors as the real SITLs are set up: flat ground, a downward rangefinder as each real one has
# (ArduCopter's simulated one 0-50 m; PX4's SIH sensor), the 'realistic' airframe (tilt 35 deg, hover 0.5),
# full 6-DOF physics; the estimate becomes ready late enough for the arm-before-ready check
SITL_ARGS = {
    "sitl-ardupilot": [
        "--flavor", "ardupilot", "--streams-until-asked", "--terrain", "flat", "--tilt-deg", "0",
        "--orientation", "pitch270", "--range-min", "0", "--range-max", "50", "--ekf-delay", "20",
    ],
    "sitl-px4": ["--flavor", "px4", "--terrain", "flat", "--rangefinder", "px4-sih", "--ekf-delay", "5"],
}  # fmt: skip
SITL_COMMON = ["--preset", "realistic", "--physics", "full", "--noise", "none"]

# ---- the autopilots' numbers the session uses -----------------------------------------------------------
MODES = {
    "ardupilot": {
        "STABILIZE": (0, 0), "ALT_HOLD": (2, 0), "GUIDED": (4, 0), "LOITER": (5, 0), "RTL": (6, 0),
        "LAND": (9, 0), "BRAKE": (17, 0), "(no such mode 99)": (99, 0),
    },
    "px4": {
        "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "AUTO.TAKEOFF": (4, 2), "AUTO.LOITER": (4, 3),
        "AUTO.RTL": (4, 5), "AUTO.LAND": (4, 6), "OFFBOARD": (6, 0), "(no such mode 15)": (15, 0),
    },
}  # fmt: skip
GUIDED = {"ardupilot": "GUIDED", "px4": "OFFBOARD"}
HAND_BACK = {
    "ardupilot": ("BRAKE", "LOITER", "RTL"),
    "px4": ("AUTO.LOITER", "AUTO.RTL"),
}  # RTL last: it lands
DISARMED_MODES = {
    "ardupilot": ("ALT_HOLD", "LOITER", "BRAKE", "RTL", "LAND", "GUIDED", "(no such mode 99)"),
    "px4": ("ALTCTL", "POSCTL", "AUTO.RTL", "AUTO.LAND", "OFFBOARD", "AUTO.LOITER", "(no such mode 15)"),
}
EARLY_MODE = {"ardupilot": "LOITER", "px4": "POSCTL"}  # a position mode, asked for before the estimate
ARM_MODE = {"ardupilot": "GUIDED", "px4": "AUTO.LOITER"}  # where the session arms
LINK_CAPS = ("PARAM_FLOAT", "PARAM_ENCODE_BYTEWISE", "PARAM_ENCODE_C_CAST", "MISSION_INT", "COMMAND_INT",
             "SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED", "MAVLINK2")  # fmt: skip
ARM_REFUSING = {"ardupilot": ("RTL", "LAND"), "px4": ("OFFBOARD",)}
EXTRA_PARAMS = {
    "ardupilot": (
        "GUID_OPTIONS",
        "WPNAV_SPEED_UP",
        "WPNAV_ACCEL_Z",
        "RNGFND1_TYPE",
        "RNGFND1_ORIENT",
        "RNGFND1_MIN",
        "RNGFND1_MAX",
        "RTL_ALT",
    ),
    "px4": ("MIS_TAKEOFF_ALT", "MPC_TKO_SPEED", "COM_DISARM_PRFLT", "RTL_RETURN_ALT"),
}
# the streamed messages the emulator sends (sitl.autopilot.streams: what it can encode), and TIMESYNC
EMULATED_STREAMS = (
    *sorted(M.mavlink_map[mid].msgname for mid in REQUESTABLE if mid != M.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
    "TIMESYNC",
)
UNKNOWN_PARAM = "CONFORM_NONE"
TAKEOFF_ALT = 20.0  # m above home (ArduCopter LOITER without a pilot sinks 2.5 m/s: room for 4 s)
STREAM_HZ = 20.0  # SET_MESSAGE_INTERVAL the session asks for
STREAMED = ("ATTITUDE", "LOCAL_POSITION_NED", "DISTANCE_SENSOR")
# SET_POSITION_TARGET_LOCAL_NED type_masks (bit set = field ignored) and what each commands here
MASKS = {
    "0x0DC0 pos+vel (the companion, ArduPilot)": (0x0DC0, "posvel"),
    "0x0DC3 z+vel (the companion, PX4)": (0x0DC3, "zvel"),
    "0x0DC7 vel": (0x0DC7, "vel"),
    "0x0DF8 pos": (0x0DF8, "pos"),
    "0x0DD3 z+vx+vz (vy ignored)": (0x0DD3, "zvel"),
    "0x0C3F accel": (0x0C3F, "accel"),
}
SP_SPEED = 2.0  # m/s north, the velocity a setpoint commands
SP_STEP = 6.0  # m north, the step a position setpoint commands
SP_ACCEL = 1.0  # m/s^2 north
SP_TIME = 4.0  # s of each setpoint test


def _mode_of(family: str, custom_mode: int) -> str:
    for name, (main, sub) in MODES[family].items():
        if family == "ardupilot" and custom_mode == main:
            return name
        if family == "px4" and custom_mode == (main << 16 | sub << 24):
            return name
    return f"custom_mode {custom_mode:#x}" if family == "px4" else f"custom_mode {custom_mode}"


def _result(r: int) -> str:
    e = M.enums["MAV_RESULT"].get(r)
    return e.name.removeprefix("MAV_RESULT_") if e else str(r)


class Gcs:
    """A ground station on one link: reads everything, keeps the autopilot's clock (its latest
    ``time_boot_ms``, advanced by the wall clock x ``speed`` between messages)."""

    def __init__(self, url: str, speed: float):
        self.mav = mavutil.mavlink_connection(url, source_system=245, source_component=190)
        self.speed = speed
        self.sysid: int | None = None
        self.family: str | None = None
        self.hb = None
        self.first_hb = None
        self._t = (0.0, time.monotonic())  # (autopilot s, wall s then)
        self.last: dict[str, object] = {}
        self.texts: list[tuple[float, str]] = []
        self.acks: list[tuple[float, int, int]] = []
        self.params: dict[str, tuple[float, int, int]] = {}  # name -> (raw value, type, count)
        self.record: dict[str, list[tuple[float, object]]] | None = None  # type -> (t, msg) while recording
        self.pos: list[tuple[float, float, float, float, float, float]] = []  # t, x, y, alt up, vx, vz up
        self.stream = None  # the setpoint sent every 0.1 s while waiting (the guided modes' stream)
        self._beat = -math.inf
        self._next_sp = -math.inf
        self._timed = False  # a time-stamped message since the last HEARTBEAT
        self._hb_t: float | None = None  # the clock at the last HEARTBEAT

    # -- the clock and the reader
    def now(self) -> float:
        t, wall = self._t
        return t + (time.monotonic() - wall) * self.speed

    def _on(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        if self.sysid is None:
            if (
                kind == "HEARTBEAT"
                and msg.get_srcComponent() == 1
                and msg.autopilot != M.MAV_AUTOPILOT_INVALID
            ):
                self.sysid = msg.get_srcSystem()
                self.family = "px4" if msg.autopilot == M.MAV_AUTOPILOT_PX4 else "ardupilot"
            else:
                return
        if msg.get_srcSystem() != self.sysid or msg.get_srcComponent() != 1:
            return
        tb = getattr(msg, "time_boot_ms", None)
        if isinstance(tb, int) and tb > 0 and kind != "PARAM_VALUE":
            self._t = (tb * 1e-3, time.monotonic())
            self._timed = True
        elif kind == "HEARTBEAT":
            # 1 Hz of autopilot time: with nothing time-stamped since the last one (ArduCopter before anyone
            # asks), it is the clock, so an autopilot slower than ``speed`` (a loaded machine) keeps time
            if not self._timed and self._hb_t is not None:
                self._t = (self._hb_t + 1.0, time.monotonic())
            self._timed = False
            self._hb_t = self._t[0]
        t = self.now()
        self.last[kind] = msg
        if self.record is not None:
            self.record.setdefault(kind, []).append((t, msg))
        if kind == "HEARTBEAT":
            self.hb = msg
            self.first_hb = self.first_hb or msg
        elif kind == "STATUSTEXT":
            self.texts.append((t, msg.text))
        elif kind == "COMMAND_ACK":
            self.acks.append((t, msg.command, msg.result))
        elif kind == "PARAM_VALUE":
            self.params[msg.param_id] = (float(msg.param_value), int(msg.param_type), int(msg.param_count))
        elif kind == "LOCAL_POSITION_NED":
            self.pos.append((tb * 1e-3, msg.x, msg.y, -msg.z, msg.vx, -msg.vz))

    def pump(self, wall_s: float) -> None:
        end = time.monotonic() + wall_s
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return
            msg = self.mav.recv_match(blocking=True, timeout=min(left, 0.05))
            if msg is not None:
                self._on(msg)
                while (msg := self.mav.recv_match(blocking=False)) is not None:
                    self._on(msg)

    def _tick(self, every) -> None:
        """Our HEARTBEAT once a wall second; ``every`` (else ``self.stream``) each 0.1 autopilot s."""
        wall = time.monotonic()
        if wall - self._beat >= 1.0:
            self._beat = wall
            self.heartbeat()
        fn = every if every is not None else self.stream
        if fn is not None and self.now() >= self._next_sp:
            fn()
            self._next_sp = self.now() + 0.1

    def wait(self, ap_s: float, every=None) -> None:
        """Read for ``ap_s`` autopilot seconds (sending as :meth:`_tick` says)."""
        end = self.now() + ap_s
        while (t := self.now()) < end:
            self._tick(every)
            self.pump(min(0.02, max(end - t, 0.0) / self.speed))

    def wait_for(self, pred, ap_s: float, every=None) -> float | None:
        """Autopilot seconds until ``pred()`` held (None: not within ``ap_s``)."""
        t0 = self.now()
        while self.now() - t0 < ap_s:
            if pred():
                return self.now() - t0
            self._tick(every)
            self.pump(0.02)
        return None

    # -- talking
    def heartbeat(self) -> None:
        self.mav.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def command(self, cmd: int, *p: float, ap_s: float = 2.0) -> dict:
        """COMMAND_LONG; every COMMAND_ACK of it and every STATUSTEXT within ``ap_s``."""
        p = tuple(p) + (0.0,) * (7 - len(p))
        t0 = self.now()
        n_ack, n_txt = len(self.acks), len(self.texts)
        self.mav.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
        self.wait(ap_s)
        acks = [_result(r) for _, c, r in self.acks[n_ack:] if c == cmd]
        texts = [s for t, s in self.texts[n_txt:] if t >= t0 - 0.05]
        return {"acks": acks, "texts": texts}

    @property
    def mode(self) -> str:
        return _mode_of(self.family, self.hb.custom_mode) if self.hb else "?"

    @property
    def armed(self) -> bool:
        return bool(self.hb and self.hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    def set_mode(self, name: str, ap_s: float = 2.0) -> dict:
        main, sub = MODES[self.family][name]
        r = self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub, ap_s=ap_s)
        r["mode after"] = self.mode
        return r

    def arm(self, on: bool = True, force: bool = False, ap_s: float = 2.0) -> dict:
        r = self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1 if on else 0, 21196 if force else 0, ap_s=ap_s)
        r["armed after"] = self.armed
        return r

    def param(self, name: str, ap_s: float = 3.0) -> tuple[float, int, int] | None:
        self.params.pop(name, None)
        for _ in range(3):
            self.mav.mav.param_request_read_send(self.sysid, 1, name.encode(), -1)
            if self.wait_for(lambda: name in self.params, ap_s / 3) is not None:
                return self.params[name]
        return None

    def param_set(self, name: str, value: float, ptype: int) -> float | None:
        """PARAM_SET (PX4 integers bytewise); the decoded value of the PARAM_VALUE answer."""
        v = value
        if self.family == "px4" and ptype in INT_TYPES:
            v = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        self.params.pop(name, None)
        self.mav.mav.param_set_send(self.sysid, 1, name.encode(), v, ptype)
        if self.wait_for(lambda: name in self.params, 3.0) is None:
            return None
        return decode_param(self.family, *self.params[name][:2])

    def position_target(self, mask: int, x=0.0, y=0.0, z=0.0, vx=0.0, vy=0.0, vz=0.0, ax=0.0) -> None:
        self.mav.mav.set_position_target_local_ned_send(
            int(self.now() * 1e3) & 0xFFFFFFFF, self.sysid, 1, M.MAV_FRAME_LOCAL_NED, mask,
            x, y, z, vx, vy, vz, ax, 0.0, 0.0, 0.0, 0.0
        )  # fmt: skip

    def attitude_target(self, pitch: float, thrust: float) -> None:
        q = [math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0]
        self.mav.mav.set_attitude_target_send(
            int(self.now() * 1e3) & 0xFFFFFFFF, self.sysid, 1, 0x07, q, 0.0, 0.0, 0.0, thrust
        )

    def here(self) -> tuple[float, float, float, float, float, float]:
        return self.pos[-1] if self.pos else (0.0,) * 6

    def close(self) -> None:
        self.mav.close()


INT_TYPES = (M.MAV_PARAM_TYPE_UINT8, M.MAV_PARAM_TYPE_INT8, M.MAV_PARAM_TYPE_UINT16, M.MAV_PARAM_TYPE_INT16,
             M.MAV_PARAM_TYPE_UINT32, M.MAV_PARAM_TYPE_INT32)  # fmt: skip


def decode_param(family: str, raw: float, ptype: int) -> float:
    """PARAM_VALUE's float -> the value: PX4 sends integers bytewise, ArduPilot casts them."""
    if family == "px4" and ptype in INT_TYPES:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return raw


def _r(v: float, nd: int = 1) -> float:
    return round(float(v), nd) + 0.0


def _window(g: Gcs, t0: float, t1: float) -> list:
    return [p for p in g.pos if t0 <= p[0] <= t1]


# ---- the session ----------------------------------------------------------------------------------------
def session(
    url: str, speed: float = 1.0, boot_timeout_s: float = 120.0, on_ground_only: bool = False
) -> dict:
    """The scripted ground-station session against the autopilot at ``url`` (running at ``speed`` x real
    time): {section: {check: answer}}. The same steps for every target; the family (from the HEARTBEAT)
    picks the mode names and the take-off sequence."""
    g = Gcs(url, speed)
    try:
        return _session(g, boot_timeout_s, on_ground_only)
    finally:
        g.close()


def _session(g: Gcs, boot_timeout_s: float, on_ground_only: bool) -> dict:
    res: dict[str, dict] = {}
    wall0 = time.monotonic()
    while g.sysid is None:
        if time.monotonic() - wall0 > boot_timeout_s:
            raise TimeoutError("no autopilot HEARTBEAT")
        g.heartbeat()
        g.pump(0.2)
    fam = g.family
    t_first = g.now()
    hb = g.first_hb
    res["identity"] = {
        "HEARTBEAT type": M.enums["MAV_TYPE"][hb.type].name,
        "HEARTBEAT autopilot": M.enums["MAV_AUTOPILOT"][hb.autopilot].name,
        "base_mode at boot (disarmed)": f"{hb.base_mode:#04x}",
        "mode at boot": _mode_of(fam, hb.custom_mode),
        "system_status at boot": M.enums["MAV_STATE"][hb.system_status].name,
    }

    # before the estimate: an arm, a mode change, what streams unasked
    early = res["before the estimate is ready"] = {}
    g.record = {}
    t_rec = g.now()
    a = g.arm()
    early["arm: acks"] = a["acks"]
    early["arm: armed after"] = a["armed after"]
    early["arm: text"] = _refusal(a["texts"])
    name = EARLY_MODE[fam]
    m = g.set_mode(name)
    early[f"mode {name}: acks"] = m["acks"]
    early[f"mode {name}: mode after"] = m["mode after"]

    # the estimate: in the family's arming mode (asked for until it is taken), an arm is accepted (and
    # disarmed at once)
    ident = res["identity"]
    arm_mode = ARM_MODE[fam]
    t_end = g.now() + boot_timeout_s * g.speed
    a = {"armed after": False}
    while g.now() < t_end:
        if g.mode != arm_mode:
            g.set_mode(arm_mode, ap_s=1.0)
        if g.mode == arm_mode:
            a = g.arm(ap_s=1.0)
            if a["armed after"]:
                break
        g.wait(1.0)
    ready = _r(g.now() - t_first, 0) if a["armed after"] else "never"
    ident[f"first arm accepted in {arm_mode} (s after the first HEARTBEAT)"] = ready
    if not a["armed after"]:
        return res
    g.arm(False)
    g.wait(2.0)
    span = g.now() - t_rec
    seen = {k: len(v) / span for k, v in g.record.items() if k not in ("COMMAND_ACK", "STATUSTEXT")}
    g.record = None
    # from boot to the estimate + 2 s: the streams of the messages the emulator has, one row each, then the
    # others by name
    st = res["streams before anyone asks"] = {}
    for name in EMULATED_STREAMS:
        v = seen.pop(name, 0.0)
        st[f"{name} (Hz)"] = _r(v, 0 if v >= 2 else 1)
    st["other messages (not emulated)"] = " ".join(k for k in sorted(seen) if seen[k] >= 0.5)

    ident["LOCAL_POSITION_NED before anyone asks"] = "yes" if g.pos else "no"

    # AUTOPILOT_VERSION and the message intervals
    r = g.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    ident["REQUEST_MESSAGE AUTOPILOT_VERSION: acks"] = r["acks"]
    av = g.last.get("AUTOPILOT_VERSION")
    if av is not None:
        v = av.flight_sw_version
        ident["flight_sw_version"] = f"{v >> 24}.{v >> 16 & 255}.{v >> 8 & 255} type {v & 255}"
        caps = M.enums["MAV_PROTOCOL_CAPABILITY"]
        have = [
            caps[b].name.removeprefix("MAV_PROTOCOL_CAPABILITY_") for b in sorted(caps) if av.capabilities & b
        ]
        have = [c for c in have if c != "ENUM_END"]
        ident["capabilities: parameters, commands, setpoints"] = " ".join(c for c in have if c in LINK_CAPS)
        ident["capabilities: others"] = " ".join(c for c in have if c not in LINK_CAPS)
    iv = res["message intervals"] = {}
    for name in STREAMED:
        mid = getattr(M, f"MAVLINK_MSG_ID_{name}")
        iv[f"SET_MESSAGE_INTERVAL {name} {STREAM_HZ:g} Hz: acks"] = g.command(
            M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / STREAM_HZ, ap_s=1.0
        )["acks"]
    r = g.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1e6 / STREAM_HZ, ap_s=1.0)
    iv["SET_MESSAGE_INTERVAL id 9999 (none such): acks"] = r["acks"]
    iv["SET_MESSAGE_INTERVAL id 9999 (none such): text"] = r["texts"][:1]

    # parameters the companion reads
    names = (
        [n for n, _ in CAL_PARAMS[fam].values()] + list(HOLD_PARAMS_BY_FAMILY[fam]) + list(EXTRA_PARAMS[fam])
    )
    pr = res["parameters"] = {}
    types = {}
    for n in dict.fromkeys(names):
        p = g.param(n)
        if p is None:
            pr[n] = "no answer"
            continue
        raw, ptype, count = p
        types[n] = ptype
        val = decode_param(fam, raw, ptype)
        tname = M.enums["MAV_PARAM_TYPE"][ptype].name.removeprefix("MAV_PARAM_TYPE_")
        pr[n] = f"{val:g} {tname}"
    pr[f"{UNKNOWN_PARAM} (no such parameter)"] = "answered" if g.param(UNKNOWN_PARAM) else "no answer"

    # DISTANCE_SENSOR on the ground
    ds = res["DISTANCE_SENSOR"] = {}
    _rangefinder(g, ds, "on the ground")

    # rates while disarmed
    _rates(g, res["message intervals"])

    # modes while disarmed
    md = res["modes while disarmed"] = {}
    for name in DISARMED_MODES[fam]:
        m = g.set_mode(name)
        md[f"{name}: acks"] = m["acks"]
        md[f"{name}: mode after"] = m["mode after"]
    # arming refusals (and an arm that is accepted)
    ar = res["arming"] = {}
    for name in ARM_REFUSING[fam]:
        g.set_mode(name)
        a = g.arm()
        ar[f"in {name}: acks"] = a["acks"]
        ar[f"in {name}: armed after"] = a["armed after"]
        ar[f"in {name}: text"] = _refusal(a["texts"])
        if a["armed after"]:
            g.arm(False, force=True)
    g.set_mode(arm_mode)
    a = g.arm()
    ar[f"in {arm_mode}: acks"] = a["acks"]
    ar[f"in {arm_mode}: armed after"] = a["armed after"]
    if not a["armed after"]:
        ar[f"in {arm_mode}: text"] = _refusal(a["texts"])
        return res
    if on_ground_only:
        g.arm(False)
        return res

    # take-off
    to = res["take-off"] = {}
    home = g.here()
    if fam == "px4":
        to[f"PARAM_SET MIS_TAKEOFF_ALT {TAKEOFF_ALT:g}: answer"] = g.param_set(
            "MIS_TAKEOFF_ALT", TAKEOFF_ALT, M.MAV_PARAM_TYPE_REAL32
        )
        r = g.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan, ap_s=0.5)
    else:
        r = g.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, TAKEOFF_ALT, ap_s=0.5)
    to["NAV_TAKEOFF: acks"] = r["acks"]
    t0 = g.now()
    seen_modes = [g.mode]

    def climbed() -> bool:
        if g.mode != seen_modes[-1]:
            seen_modes.append(g.mode)
        return g.here()[3] - home[3] > TAKEOFF_ALT - 0.5

    reached = g.wait_for(climbed, 40.0)
    to["modes from NAV_TAKEOFF to the altitude"] = " > ".join(seen_modes)
    g.wait(4.0)
    climb = _window(g, t0, g.now())
    to[f"time to {TAKEOFF_ALT - 0.5:g} m (s)"] = _r(reached) if reached is not None else "not reached"
    to["fastest climb (m/s)"] = _r(max((p[5] for p in climb), default=0.0))
    to["altitude 4 s after (m)"] = _r(g.here()[3] - home[3])
    to["mode after"] = g.mode
    if reached is None:
        return res
    _rangefinder(g, ds, f"at {TAKEOFF_ALT:g} m")

    # into the guided mode, holding here: its stream runs whenever the session waits in it
    def hold_sp():
        x, y, alt = hold_at
        g.position_target(0x0DF8, x=x, y=y, z=-alt)

    def engage() -> dict:
        nonlocal hold_at
        hold_at = (g.here()[1], g.here()[2], home[3] + TAKEOFF_ALT)
        g.stream = hold_sp
        g.wait(1.0)  # PX4 takes OFFBOARD only once the stream runs
        m = g.set_mode(gm)
        g.wait_for(lambda: abs(g.here()[3] - home[3] - TAKEOFF_ALT) < 0.5, 15.0)
        g.wait(2.0)
        return m

    gm = GUIDED[fam]
    hold_at = g.here()[1:4]
    m = engage()
    res["modes while armed"] = {f"{gm} (in the air): acks": m["acks"], f"{gm}: mode after": m["mode after"]}

    # setpoint masks
    sp = res["setpoint masks"] = {}
    for label, (mask, what) in MASKS.items():
        if g.mode != gm:
            engage()
        _setpoint(g, sp, label, mask, what)
        hold_at = (g.here()[1], g.here()[2], home[3] + TAKEOFF_ALT)
        g.wait(3.0)

    # attitude targets: the thrust semantics
    at = res["attitude targets"] = {}
    hover_name = CAL_PARAMS[fam]["hover"][0]
    hover = decode_param(fam, *g.params[hover_name][:2]) if hover_name in g.params else 0.5
    pre = ""
    if fam == "ardupilot":
        _attitude(g, at, "GUID_OPTIONS 0, level, thrust 0.5", 0.0, 0.5)
        _attitude(g, at, "GUID_OPTIONS 0, level, thrust 0.7", 0.0, 0.7)
        engage()
        at["PARAM_SET GUID_OPTIONS 8: answer"] = g.param_set(
            "GUID_OPTIONS", GUID_OPTIONS_THRUST_BIT, types.get("GUID_OPTIONS", M.MAV_PARAM_TYPE_INT32)
        )
        pre = "GUID_OPTIONS 8, "
    _attitude(g, at, pre + f"level, thrust {hover_name}", 0.0, hover)
    engage()
    _attitude(g, at, pre + f"pitch -0.2 rad, thrust {hover_name}", -0.2, hover)
    engage()
    g.wait(3.0)

    # the setpoint stream stops
    tm = res["setpoint stream stops"] = {}
    tmo_name = HOLD_PARAMS_BY_FAMILY[fam][0]
    tm[f"{tmo_name}"] = pr.get(tmo_name)
    g.wait(3.0, lambda: g.position_target(0x0DC7, vx=SP_SPEED))
    g.stream = None
    n0, t0 = len(g.pos), g.now()
    first: dict[str, float] = {}

    def watch() -> bool:
        if len(g.pos) > n0 and abs(g.here()[4]) < 0.3:
            first.setdefault("stop", g.now() - t0)
        if g.mode != gm:
            first.setdefault("mode", g.now() - t0)
        return len(first) == 2

    g.wait_for(watch, 10.0)
    tm["north speed below 0.3 m/s after (s)"] = _r(first["stop"]) if "stop" in first else "not in 10 s"
    tm["mode changed after (s)"] = _r(first["mode"]) if "mode" in first else "not in 10 s"
    tm["mode then"] = g.mode
    g.wait(3.0)
    tm["climb rate 3 s later (m/s)"] = _r(g.here()[5])

    # hand-back modes
    hb_res = res["hand-back modes"] = {}
    for name in HAND_BACK[fam]:
        engage()
        alt0 = g.here()[3]
        g.stream = None
        m = g.set_mode(name, ap_s=0.5)
        hb_res[f"{name}: acks"] = m["acks"]
        g.wait(HAND_BACK_S - 0.5)
        p = g.here()
        hb_res[f"{name}: mode {HAND_BACK_S:g} s after"] = g.mode
        hb_res[f"{name}: altitude change in {HAND_BACK_S:g} s (m)"] = _r(p[3] - alt0)
        hb_res[f"{name}: climb rate at the end (m/s)"] = _r(p[5])
        hb_res[f"{name}: horizontal speed at the end (m/s)"] = _r(math.hypot(p[4], _vy(g)))
    return res


def _refusal(texts: list[str]) -> list[str]:
    """The STATUSTEXT that says why (not the logger's file name PX4 announces at arming)."""
    return [t for t in texts if re.search(r"arm|denied|fail|reject|not available", t, re.I)][:1]


HAND_BACK_S = 4.0  # s each hand-back mode is watched


def _vy(g: Gcs) -> float:
    m = g.last.get("LOCAL_POSITION_NED")
    return m.vy if m is not None else 0.0


HOLD_PARAMS_BY_FAMILY = {f.value: names for f, names in HOLD_PARAMS.items()}


def _rangefinder(g: Gcs, ds: dict, where: str) -> None:
    g.wait(1.0)
    msg = g.last.get("DISTANCE_SENSOR")
    if msg is None:
        ds[where] = "none"
        return
    ds[f"{where}: current_distance (cm)"] = msg.current_distance
    ds[f"{where}: signal_quality"] = msg.signal_quality
    if where == "on the ground":
        ds["min_distance, max_distance (cm)"] = f"{msg.min_distance}, {msg.max_distance}"
        ds["type"] = M.enums["MAV_DISTANCE_SENSOR"][msg.type].name.removeprefix("MAV_DISTANCE_SENSOR_")
        ds["orientation"] = msg.orientation
        ds["covariance"] = msg.covariance
        ds["horizontal_fov, vertical_fov (rad)"] = f"{msg.horizontal_fov:g}, {msg.vertical_fov:g}"
        ds["quaternion"] = " ".join(f"{q:g}" for q in msg.quaternion)
        ds["id"] = msg.id


def _rates(g: Gcs, out: dict) -> None:
    g.record = {}
    g.wait(5.0)
    rec, g.record = g.record, None
    for name in STREAMED:
        ts = [m.time_boot_ms * 1e-3 for _, m in rec.get(name, [])]
        rate = (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 2 and ts[-1] > ts[0] else 0.0
        out[f"{name} measured (Hz, asked {STREAM_HZ:g})"] = _r(rate, 0)


def _setpoint(g: Gcs, out: dict, label: str, mask: int, what: str) -> None:
    """Send one kind of SET_POSITION_TARGET_LOCAL_NED for SP_TIME s at 10 Hz; how the vehicle moved."""
    x0, y0, alt0 = g.here()[1:4]
    t0 = g.now()

    def send():
        dt = g.now() - t0
        if what == "posvel":
            g.position_target(mask, x=x0 + SP_SPEED * dt, y=y0, z=-alt0, vx=SP_SPEED)
        elif what == "zvel":
            g.position_target(mask, z=-alt0, vx=SP_SPEED)
        elif what == "vel":
            g.position_target(mask, vx=SP_SPEED)
        elif what == "pos":
            g.position_target(mask, x=x0 + SP_STEP, y=y0, z=-alt0)
        else:
            g.position_target(mask, ax=SP_ACCEL)

    g.wait(SP_TIME, send)
    p = g.here()
    out[f"{label}: north speed at the end (m/s)"] = _r(p[4])
    out[f"{label}: moved north (m)"] = _r(p[1] - x0)
    out[f"{label}: altitude change (m)"] = _r(p[3] - alt0)
    out[f"{label}: mode after"] = g.mode


def _attitude(g: Gcs, out: dict, label: str, pitch: float, thrust: float) -> None:
    alt0 = g.here()[3]
    t0 = g.now()
    g.wait(3.0, lambda: g.attitude_target(pitch, thrust))
    w = _window(g, t0 + 2.0, g.now())
    vz = sum(p[5] for p in w) / len(w) if w else math.nan
    out[f"{label}: climb rate in s 2-3 (m/s)"] = _r(vz)
    out[f"{label}: altitude change in 3 s (m)"] = _r(g.here()[3] - alt0)
    out[f"{label}: north speed at 3 s (m/s)"] = _r(g.here()[4])


# ---- running the targets --------------------------------------------------------------------------------
@dataclass
class Running:
    url: str
    proc: subprocess.Popen
    stop: object  # callable


def _start(target: str, folder: Path | None, speed: float, extra: tuple[str, ...], link) -> Running:
    family, kind = TARGETS[target]
    if kind is not None:
        ap = realsitl.start(kind, INSTANCES[kind], speed=speed, folder=folder)
        url = ap.companion_url
        if kind == "px4":
            # PX4's rcS sends its onboard link to 14549 for every instance above 9 (px4-rc.mavlink): talk to
            # the port it listens on (14580 + N) instead; it answers whoever talks to it
            url = f"udpout:127.0.0.1:{14580 + ap.instance}"
        return Running(url, ap.proc, ap.stop)
    out, url = link or SITL_LINKS[target]
    workdir = Path(tempfile.mkdtemp(prefix=f"conformance-{target}-"))
    argv = [sys.executable, "-m", "sitl", "--out", out, "--speedup", f"{speed:g}", *SITL_COMMON]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    with open(workdir / "sitl.out", "w") as log:
        proc = subprocess.Popen(
            argv + SITL_ARGS[target] + list(extra), stdout=log, stderr=subprocess.STDOUT, env=env, cwd=workdir
        )

    def stop():
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()

    return Running(url, proc, stop)


def run_target(
    target: str,
    folder: Path | None = None,
    *,
    speed: float | None = None,
    extra: tuple[str, ...] = (),
    link: tuple[str, str] | None = None,
    on_ground_only: bool = False,
) -> dict:
    """Start ``target``, run :func:`session` on it, stop it. ``speed``, ``extra`` (more ``sitl`` arguments)
    and ``link`` (the sitl's --out and the session's URL) override the report's set-up (our flavors only)."""
    t0 = time.monotonic()
    speed = SPEED[target] if speed is None else speed
    run = _start(target, folder, speed, extra, link)
    try:
        res = session(run.url, speed, on_ground_only=on_ground_only)
    finally:
        run.stop()
    res["run"] = {"wall s": round(time.monotonic() - t0), "speed": speed}
    return res


# ---- the report -----------------------------------------------------------------------------------------
SECTIONS = (
    "identity", "before the estimate is ready", "streams before anyone asks",
    "message intervals",
    "parameters", "DISTANCE_SENSOR", "modes while disarmed", "arming", "take-off", "modes while armed",
    "setpoint masks", "attitude targets", "setpoint stream stops", "hand-back modes", "run",
)  # fmt: skip
# numbers within these of the real autopilot's agree (key patterns, first match): physics differ by airframe
TOLERANCE = (
    ("*(Hz*", 0.1, "rel"),
    ("*(m/s)*", 0.5, "abs"),
    ("*(m)*", 1.0, "abs"),
    ("*(s)*", 1.0, "abs"),
    ("*(cm)*", 50.0, "abs"),
)
# (family or "*", "section: check" pattern) -> why the flavor's different answer stays (first match)
_BOOT = (
    "boot: the real estimators need their sensors to settle (ArduCopter's EKF3 waits for GPS, ~40 s; PX4's "
    "heading check) and refuse with their own pre-arm texts meanwhile; ours has one readiness time "
    "(`--ekf-delay`, 20 s / 5 s here, 1 s by default so tests start fast) and one refusal text"
)
_AIRFRAME = (
    "the airframe: ours flies the `realistic` preset (1.5 kg, hover throttle 0.5, tilt limit 35 deg); the "
    "real SITLs fly their own frames, so hover throttle, tilt limit and everything that follows from them "
    "differ; the companion reads these parameters rather than assuming them"
)
_LOOPS = (
    "the inner loops: ours are the thesis's PID loops (`sitl/autopilot/control.py`), which overshoot a 2 m/s "
    "step by up to 1 m/s and settle in a few seconds, where ArduCopter and PX4 shape jerk-limited "
    "trajectories; changing them would change the thesis flights, which must stay bit-identical"
)
_DRAG = (
    "PX4 SIH's drag: at 0.2 rad of pitch SIH settles near 2 m/s, ours (no drag model) keeps accelerating; "
    "attitude-mode flights against PX4 SIH are slower for the same pitch"
)
_PX4_RTL = (
    "PX4's RTL climbs to RTL_RETURN_ALT along its auto-mode trajectory (its climb speed, acceleration and "
    "jerk limits); ours climbs at MPC_Z_VEL_MAX_UP (3 m/s) and descends once it is above home"
)
REASONS: dict[tuple[str, str], str] = {
    # -- both families
    ("*", "identity: first arm accepted*"): _BOOT,
    ("*", "before the estimate is ready: arm: text"): _BOOT,
    ("*", "identity: capabilities: others"): (
        "not emulated: missions, fences, rally points, FTP, terrain, compass calibration, flight termination "
        "(the companion uses none of them); ours announces only what it implements"
    ),
    ("*", "DISTANCE_SENSOR: *signal_quality"): (
        "ours is a MAVLink LiDAR that reports its quality (100, or 1 = invalid on a no-return reading), "
        "which the companion reads; ArduCopter's simulated rangefinder and PX4 SIH's sensor report 0 "
        "(unknown)"
    ),
    ("*", "setpoint masks: 0x0C3F accel*"): (
        "acceleration setpoints are not emulated (held as a stop): the companion never sends them. Real "
        "ArduCopter flies them, PX4 SIH too (against its drag)"
    ),
    ("*", "setpoint masks: *"): _LOOPS,
    ("*", "hand-back modes: *horizontal speed*"): _LOOPS,
    # -- ArduPilot
    ("ardupilot", "parameters: MOT_THST_HOVER"): _AIRFRAME,
    ("ardupilot", "parameters: ANGLE_MAX"): _AIRFRAME,
    ("ardupilot", "parameters: RNGFND1_TYPE"): (
        "configuration: the real SITL uses its simulated rangefinder driver (type 100), ours stands for a "
        "MAVLink LiDAR (type 10), which is what the companion's sensor is on a real vehicle"
    ),
    ("ardupilot", "DISTANCE_SENSOR: type"): (
        "configuration: ArduCopter reports its SITL driver as UNKNOWN; a MAVLink LiDAR (ours, type 10) is "
        "reported with the type the LiDAR sends (LASER)"
    ),
    ("ardupilot", "attitude targets: GUID_OPTIONS 8*"): (
        "thrust as thrust (GUID_OPTIONS bit 3): both boost the thrust by 1/cos(tilt) (ours as "
        "AC_AttitudeControl_Multi::get_throttle_boosted does), but real ArduCopter climbs on its stored "
        "MOT_THST_HOVER (0.39, above the 0.36 its SITL frame hovers on) while ours reports its true hover "
        "(`sitl --hover-param-error` reports it off). The companion learns the hover in flight "
        "(`HoverEstimator`) and sends the vertical thrust where ATC_ANGLE_BOOST is 1"
    ),
    ("ardupilot", "take-off: time to *"): (
        "ArduCopter's take-off also limits the jerk and spools the motors up first: it reaches the altitude "
        "later; its climb speed (WPNAV_SPEED_UP) and acceleration (WPNAV_ACCEL_Z) are ours"
    ),
    ("ardupilot", "attitude targets: GUID_OPTIONS 0*north speed*"): (
        "a level attitude target does not hold the position: the vehicle keeps the speed the segment before "
        "left it with, which differs by the inner loops (see the setpoint masks)"
    ),
    ("ardupilot", "hand-back modes: LOITER*"): (
        "LOITER without a pilot: both read the absent throttle stick as minimum and descend (real "
        "ArduCopter at 2.5 m/s, PILOT_SPEED_DN 0 = PILOT_SPEED_UP, until it lands); the rate differs by the "
        "inner loops. The companion holds in BRAKE where no pilot is on the sticks"
    ),
    ("ardupilot", "hand-back modes: RTL*"): (
        "RTL: ours returns at its return speed at once; ArduCopter accelerates toward it (WPNAV_ACCEL); "
        "the climb and the hold of the altitude agree"
    ),
    # -- PX4
    ("px4", "identity: mode at boot"): (
        "PX4 1.17 without RC boots in Hold (AUTO.LOITER); ours boots in POSCTL. Not changed here: the boot "
        "mode is what a PX4 reboot comes back in, which tests/test_reboot.py, tests/integration and the "
        "reboot rows of docs/reliability.md record; left for the lead to change with them"
    ),
    (
        "px4",
        "identity: base_mode at boot (disarmed)",
    ): "follows from the boot mode (above): AUTO.LOITER's bits",
    ("px4", "identity: system_status at boot"): (
        "PX4's first HEARTBEAT goes out before the commander has run (UNINIT, then STANDBY within a second); "
        "ours is STANDBY from the first"
    ),
    ("px4", "before the estimate is ready: mode POSCTL*"): (
        "real PX4 has a position estimate before it may arm (its heading check comes later) and takes POSCTL "
        "then; ours has one readiness time for both (`--ekf-delay`)"
    ),
    ("px4", "streams before anyone asks: GLOBAL_POSITION_INT (Hz)"): (
        "PX4's 50 Hz stream carries what its estimator published (44-46 Hz measured); ours sends in whole "
        "10 ms periods, 50 Hz"
    ),
    ("px4", "streams before anyone asks: other messages*"): (
        "not emulated: the companion reads none of them (it asks for what it needs)"
    ),
    ("px4", "parameters: MPC_TILTMAX_AIR"): _AIRFRAME,
    ("px4", "attitude targets: pitch*altitude*"): (
        "SIH's own hover thrust is below MPC_THR_HOVER (level, it climbs on that thrust), so at 0.2 rad the "
        "cos(pitch) loss about cancels; ours hovers exactly on it level and sinks when pitched (thrust "
        "cos 0.2 < weight). The companion's altitude loop closes either in attitude mode"
    ),
    ("px4", "attitude targets: level*"): (
        "SIH's own hover thrust is below MPC_THR_HOVER: on that thrust it climbs slowly; ours hovers on it"
    ),
    ("px4", "setpoint stream stops: north speed*"): (
        "after the offboard loss PX4 brakes along its jerk-limited trajectory; ours stops at once (its "
        "loops, see the setpoint masks)"
    ),
    ("px4", "setpoint stream stops: climb rate*"): _PX4_RTL,
    ("px4", "hand-back modes: AUTO.RTL: altitude*"): _PX4_RTL,
    ("px4", "hand-back modes: AUTO.RTL: climb*"): _PX4_RTL,
    ("px4", "attitude targets: *north speed*"): _DRAG,
    ("px4", "take-off: *"): (
        "PX4's take-off: it climbs slowly off the ground (its land detector and the smooth take-off ramp at "
        "MPC_TKO_SPEED) and then at up to MPC_Z_V_AUTO_UP; ours climbs at MPC_TKO_SPEED throughout"
    ),
}
HEADER = """# Conformance: the real autopilots and our flavors, side by side

Generated by `python -m tools.conformance` (this file and `conformance.json` beside it; `--targets` runs
some targets and keeps the others' recorded answers, `--render` only rewrites this file). One scripted
ground-station session (`tools.conformance.session`) runs against each target's MAVLink link; the same code
for all four, the family named by the HEARTBEAT choosing the mode names. Times and rates are the
autopilot's own (`time_boot_ms`). Columns: the real autopilot, our flavor, and whether they agree (`=`
equal, `~` within the tolerance of the physics -- {tol} --, `!=` differs, with its reason below).

Targets:
- **ArduCopter**: real ArduCopter V4.7.0-dev SITL (`tools.realsitl`, `--speedup {sp_ac:g}`, its simulated
  downward rangefinder), flat ground.
- **PX4**: real PX4 v1.17 SIH SITL (`tools.realsitl`, real time).
- **ours**: `python -m sitl {common}` with, for ArduPilot, `{sitl_ap}` and, for PX4, `{sitl_px4}`.

The four runs took {wall} s of wall time one after the other (the `run` rows; PX4 SIH runs in real time);
the report is not part of `make test`. `tests/tools/test_conformance.py` checks that this file is what
the JSON renders to and that every difference has its reason.

Differences the first runs found and the flavors now answer like the real autopilots
(`sitl/autopilot/*`, each with its test in `tests/sitl/test_conformance_fixes.py`):
{fixed}
"""
FIXED = (
    "SET_MESSAGE_INTERVAL of a message the autopilot has no stream for: ArduPilot DENIED with "
    '"No ap_message for mavlink id (N)", PX4 FAILED (both accepted it)',
    "AUTOPILOT_VERSION: PX4 announces PARAM_ENCODE_BYTEWISE and version type 64 (alpha)",
    "PX4 MPC_Z_VEL_MAX_DN 1.5 m/s (was 1) and RTL_RETURN_ALT 30 m (was 60); PX4 answers a mode it does not "
    "have TEMPORARILY_REJECTED (was DENIED)",
    "PX4's unasked onboard streams: ATTITUDE 100 Hz, LOCAL_POSITION_NED 30, GLOBAL_POSITION_INT 50, "
    "SYS_STATUS and EXTENDED_SYS_STATE 5 (were 50, 50, 10, 2, 2), SYSTEM_TIME 1, HOME_POSITION 0.5 and "
    "TIMESYNC requests at 10 Hz (were none)",
    "ArduCopter: ANGLE_MAX and PILOT_SPEED_UP/DN are INT16, PILOT_SPEED_DN 0 (= PILOT_SPEED_UP; was 150), "
    'WPNAV_ACCEL_Z 100 cm/s^2; "Arm: RTL mode not armable" names the mode; a TIMESYNC request every 10 s',
    "the take-off climbs to its altitude accelerated and braked at the vertical acceleration (ArduCopter "
    "WPNAV_ACCEL_Z 1 m/s^2, at most WPNAV_SPEED_UP): ours reached 19.5 m after 7.4 s before the fix, "
    "ArduCopter after 10.9 s (now: the take-off rows)",
)


def _fmt(v) -> str:
    if v is None:
        return "--"
    if isinstance(v, list):
        return ", ".join(_fmt(x) for x in v) if v else "(none)"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v).replace("|", "\\|")


def agree(key: str, real, ours) -> str:
    """ "=" equal, "~" within the key's tolerance, "!=" differs."""
    if real == ours and isinstance(real, bool) == isinstance(ours, bool):  # True is not 1 here
        return "="
    if isinstance(real, (int, float)) and isinstance(ours, (int, float)) and not isinstance(real, bool):
        for pat, tol, how in TOLERANCE:
            if fnmatch.fnmatchcase(key, pat):
                lim = tol * abs(real) if how == "rel" else tol
                return "~" if abs(real - ours) <= lim else "!="
    return "!="


def reason(family: str, section: str, key: str) -> str | None:
    check = f"{section}: {key}"
    for fam in (family, "*"):  # the family's own reasons first
        for (f, pat), why in REASONS.items():
            if f == fam and fnmatch.fnmatchcase(check, pat):
                return why
    return None


def differences(results: dict) -> list[tuple[str, str, str, object, object, str | None]]:
    """Every check where a flavor differs from its real autopilot: (family, section, key, real, ours,
    reason or None)."""
    out = []
    for real_t, ours_t in PAIRS:
        fam = TARGETS[real_t][0]
        real, ours = results.get(real_t), results.get(ours_t)
        if real is None or ours is None:
            continue
        for sec in SECTIONS:
            if sec == "run":
                continue
            a, b = real.get(sec, {}), ours.get(sec, {})
            for key in list(dict.fromkeys([*a, *b])):
                if agree(key, a.get(key), b.get(key)) == "!=":
                    out.append((fam, sec, key, a.get(key), b.get(key), reason(fam, sec, key)))
    return out


def render(results: dict) -> str:
    tol = "rates within 10 %, speeds 0.5 m/s, distances 1 m, times 1 s, ranges 50 cm"  # TOLERANCE
    lines = [
        HEADER.format(
            tol=tol, sp_ac=SPEED["arducopter"], common=" ".join(SITL_COMMON),
            sitl_ap=" ".join(SITL_ARGS["sitl-ardupilot"]), sitl_px4=" ".join(SITL_ARGS["sitl-px4"]),
            wall=sum(r.get("run", {}).get("wall s", 0) for r in results.values()),
            fixed="\n".join(f"- {f}" for f in FIXED),
        )
    ]  # fmt: skip
    notes: dict[str, int] = {}
    for sec in SECTIONS:
        keys = list(dict.fromkeys(k for t in TARGETS for k in results.get(t, {}).get(sec, {})))
        if not keys:
            continue
        lines += [
            f"## {sec}",
            "",
            "| check | ArduCopter | ours | | PX4 | ours | |",
            "|---|---|---|---|---|---|---|",
        ]
        for key in keys:
            row = [key.replace("|", "\\|")]
            for real_t, ours_t in PAIRS:
                fam = TARGETS[real_t][0]
                a = results.get(real_t, {}).get(sec, {})
                b = results.get(ours_t, {}).get(sec, {})
                if key not in a and key not in b:
                    row += ["", "", ""]
                    continue
                mark = ""
                if sec != "run" and real_t in results and ours_t in results:
                    mark = agree(key, a.get(key), b.get(key))
                    if mark == "!=":
                        why = reason(fam, sec, key) or "**not explained**"
                        n = notes.setdefault(why, len(notes) + 1)
                        mark = f"!= [{n}]"
                row += [_fmt(a.get(key)), _fmt(b.get(key)), mark]
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    if notes:
        lines += ["## Why the differences stay", ""]
        lines += [f"{n}. {why}" for why, n in notes.items()]
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tools.conformance", description=__doc__.splitlines()[0])
    p.add_argument("--targets", default=",".join(TARGETS), help=f"comma-separated, of {', '.join(TARGETS)}")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="the report (.md); its JSON goes beside it")
    p.add_argument("--render", action="store_true", help="only rewrite the report from its JSON")
    args = p.parse_args(argv)
    targets = [t.strip() for t in args.targets.split(",") if t.strip()]
    bad = [t for t in targets if t not in TARGETS]
    if bad:
        print(
            f"tools.conformance: error: unknown target {bad[0]!r} (one of {', '.join(TARGETS)})",
            file=sys.stderr,
        )
        return EXIT_USAGE
    jpath = args.out.with_suffix(".json")
    results = json.loads(jpath.read_text()) if jpath.exists() else {}
    if not args.render:
        folder, why = realsitl.find()
        for t in targets:
            if TARGETS[t][1] is not None and folder is None:
                print(f"tools.conformance: {t} skipped: {why}", file=sys.stderr)
                continue
            print(f"tools.conformance: {t} ...", file=sys.stderr, flush=True)
            results[t] = run_target(t, folder)
            print(
                f"tools.conformance: {t} done in {results[t]['run']['wall s']} s", file=sys.stderr, flush=True
            )
            jpath.write_text(json.dumps(results, indent=1) + "\n")  # in the session's order
    args.out.write_text(render(json.loads(jpath.read_text()) if jpath.exists() else results))
    return 0


if __name__ == "__main__":
    sys.exit(main())

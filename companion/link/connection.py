"""The MAVLink link to the autopilot: connect, identify, stream, command.

``Link`` is non-blocking: ``poll()`` drains every pending message, updates what the
link knows about the autopilot (flavor, mode, armed, autopilot time, link loss,
reboots), drives the outstanding operations (commands awaiting COMMAND_ACK, mode
switches awaiting the heartbeat, the GUID_OPTIONS parameter) and returns the
messages for the pipeline. Retries are paced by the autopilot's heartbeats, so
speed-up and lockstep change nothing; only link loss uses the local monotonic clock
(when the link is gone, so is autopilot time).
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from companion.link import encode  # noqa: E402
from companion.link.encode import Flavor, command_name, result_name  # noqa: E402

log = logging.getLogger(__name__)
mavlink = mavutil.mavlink

COMPANION_COMPONENT = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
# Heartbeats from these vehicle types are never the autopilot.
_NOT_AUTOPILOT_TYPES = {
    mavlink.MAV_TYPE_GCS,
    mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
    mavlink.MAV_TYPE_GIMBAL,
    mavlink.MAV_TYPE_ADSB,
    mavlink.MAV_TYPE_CAMERA,
    mavlink.MAV_TYPE_ANTENNA_TRACKER,
}
_TIMED_TYPES = ("ATTITUDE", "LOCAL_POSITION_NED", "DISTANCE_SENSOR", "SYSTEM_TIME", "GLOBAL_POSITION_INT")
REBOOT_BACKSTEP_S = 0.05  # time_boot_ms going back more than this on one message type = reboot


class LinkError(RuntimeError):
    """The connection cannot be opened or used."""


def open_connection(
    conn,
    baud: int = 57600,
    source_system: int = 1,
    source_component: int = COMPANION_COMPONENT,
):
    """A pymavlink ``mavfile`` for any connection string (udpin:, udpout:, tcp:, serial path with baud).

    An existing ``mavfile`` (e.g. a ``companion.link.memory.PipeEnd``) is returned as it is.
    """
    if isinstance(conn, mavutil.mavfile):
        return conn
    if not isinstance(conn, str) or not conn:
        raise LinkError(f"connection must be a pymavlink connection string or a mavfile, got {conn!r}")
    try:
        return mavutil.mavlink_connection(
            conn,
            baud=baud,
            source_system=source_system,
            source_component=source_component,
            autoreconnect=True,
        )
    except Exception as e:  # pymavlink raises OSError, SerialException, ValueError ...
        raise LinkError(f"cannot open MAVLink connection {conn!r}: {e}") from e


class Op:
    """An operation awaiting the autopilot (a command, a mode switch, a parameter). Non-blocking."""

    PENDING, DONE, FAILED = "pending", "done", "failed"

    def __init__(self, name: str, max_tries: int | None = 5, retry_heartbeats: int = 2):
        self.name = name
        self.state = Op.PENDING
        self.error = ""
        self.tries = 0
        self.max_tries = max_tries
        self.retry_heartbeats = retry_heartbeats
        self._hb_since_send = 0
        self.started = False

    @property
    def pending(self) -> bool:
        return self.state == Op.PENDING

    @property
    def ok(self) -> bool:
        return self.state == Op.DONE

    def done(self) -> None:
        self.state = Op.DONE
        log.info("%s: done", self.name)

    def fail(self, error: str) -> None:
        self.state = Op.FAILED
        self.error = error
        log.warning("%s failed: %s", self.name, error)

    # --- driven by the Link --------------------------------------------------------------------
    def start(self, link: Link) -> None:
        self.started = True
        self._send(link)

    def _send(self, link: Link) -> None:
        self.tries += 1
        self._hb_since_send = 0
        self.send(link)

    def on_heartbeat(self, link: Link) -> None:
        """One autopilot heartbeat has passed: resend if nothing came back in ``retry_heartbeats``."""
        self._hb_since_send += 1
        if self.pending and self._hb_since_send >= self.retry_heartbeats:
            if self.max_tries is not None and self.tries >= self.max_tries:
                self.fail(self.timeout_message())
            else:
                log.info("%s: no answer, retrying (try %d)", self.name, self.tries + 1)
                self._send(link)

    def timeout_message(self) -> str:
        return f"no answer after {self.tries} tries"

    def send(self, link: Link) -> None:
        raise NotImplementedError

    def on_message(self, link: Link, msg) -> None:
        pass

    def key(self):
        """Ops with the same key run one at a time (COMMAND_ACK names only the command)."""
        return self.name


class CommandOp(Op):
    """COMMAND_LONG awaiting its COMMAND_ACK; ``retry_results`` retry, other non-ACCEPTED results fail."""

    def __init__(
        self,
        command: int,
        params=(0, 0, 0, 0, 0, 0, 0),
        name: str | None = None,
        max_tries: int | None = 5,
        retry_results=(),
        accept_any: bool = False,
    ):
        super().__init__(name or command_name(command), max_tries=max_tries)
        self.command = command
        self.params = tuple(float(p) for p in params) + (0.0,) * (7 - len(params))
        self.retry_results = set(retry_results)
        self.accept_any = accept_any
        self.result: int | None = None

    def key(self):
        return ("cmd", self.command)

    def send(self, link: Link) -> None:
        self._st_seq = link.statustext_seq
        link.send(
            mavlink.MAVLink_command_long_message(
                link.target_system, link.target_component, self.command, self.tries - 1, *self.params
            )
        )

    def timeout_message(self) -> str:
        return f"no COMMAND_ACK for {command_name(self.command)} after {self.tries} tries"

    def on_message(self, link: Link, msg) -> None:
        if msg.get_type() != "COMMAND_ACK" or msg.command != self.command:
            return
        self.result = msg.result
        self.on_ack(link, msg.result)

    def on_ack(self, link: Link, result: int) -> None:
        if result == mavlink.MAV_RESULT_ACCEPTED or self.accept_any:
            if result != mavlink.MAV_RESULT_ACCEPTED:
                log.info("%s: autopilot answered %s", self.name, result_name(result))
            self.done()
        elif result == mavlink.MAV_RESULT_IN_PROGRESS:
            pass
        elif result in self.retry_results and (self.max_tries is None or self.tries < self.max_tries):
            log.info("%s: %s, will retry", self.name, result_name(result))
        else:
            said = ""
            if link.statustext_seq != getattr(self, "_st_seq", link.statustext_seq):
                said = f' (autopilot: "{link.last_statustext}")'
            self.fail(f"autopilot answered {result_name(result)} to {command_name(self.command)}{said}")


class ModeOp(CommandOp):
    """DO_SET_MODE, confirmed by the heartbeat's custom_mode.

    PX4 >= 1.17 answers with two COMMAND_ACKs (the receiver's ACCEPTED, then the commander's verdict),
    so an ACCEPTED is not the end: the mode counts as set when the heartbeat shows it; a later
    rejection fails (or is retried when temporary).
    """

    def __init__(self, flavor: Flavor, mode: str, max_tries: int | None = 30):
        super().__init__(
            mavlink.MAV_CMD_DO_SET_MODE,
            encode.mode_params(flavor, mode),
            name=f"set mode {mode}",
            max_tries=max_tries,
            # ArduPilot answers FAILED ("GUIDED requires position") until its EKF has a position: retry.
            retry_results=(mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_FAILED),
        )
        self.mode = mode
        self.flavor = flavor

    def start(self, link: Link) -> None:
        if link.custom_mode is not None and encode.mode_matches(self.flavor, link.custom_mode, self.mode):
            self.started = True
            self.done()
            return
        super().start(link)

    def on_ack(self, link: Link, result: int) -> None:
        if result in (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS):
            return  # wait for the heartbeat
        super().on_ack(link, result)

    def on_message(self, link: Link, msg) -> None:
        if msg.get_type() == "HEARTBEAT" and link.is_autopilot(msg):
            if encode.mode_matches(self.flavor, msg.custom_mode, self.mode):
                self.done()
            return
        super().on_message(link, msg)


class ArmOp(CommandOp):
    """ARM_DISARM, confirmed by the heartbeat's armed flag. Arming refusals before the EKF is ready retry."""

    def __init__(self, arm: bool = True, max_tries: int | None = 30):
        super().__init__(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
            (1.0 if arm else 0.0,),
            name="arm" if arm else "disarm",
            max_tries=max_tries,
            retry_results=(
                mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
                mavlink.MAV_RESULT_FAILED,
                mavlink.MAV_RESULT_DENIED,
            ),
        )
        self.arm = arm
        self._acked = False

    def start(self, link: Link) -> None:
        if link.armed == self.arm:
            self.started = True
            self.done()
            return
        super().start(link)

    def on_ack(self, link: Link, result: int) -> None:
        if result == mavlink.MAV_RESULT_ACCEPTED:
            self._acked = True
            if link.armed == self.arm:
                self.done()
            return
        super().on_ack(link, result)

    def on_message(self, link: Link, msg) -> None:
        if msg.get_type() == "HEARTBEAT" and link.is_autopilot(msg):
            if link.armed == self.arm:
                self.done()
            return
        super().on_message(link, msg)


class ParamBitOp(Op):
    """Make sure bits ``mask`` of int parameter ``param`` are set: read, set if needed, verify."""

    def __init__(self, param: str, mask: int, max_tries: int | None = 5):
        super().__init__(f"set {param} |= {mask}", max_tries=max_tries)
        self.param = param
        self.mask = mask
        self.value: int | None = None
        self._set_value: int | None = None

    def key(self):
        return ("param", self.param)

    def send(self, link: Link) -> None:
        pid = self.param.encode()
        if self._set_value is None:
            link.send(
                mavlink.MAVLink_param_request_read_message(link.target_system, link.target_component, pid, -1)
            )
        else:
            link.send(
                mavlink.MAVLink_param_set_message(
                    link.target_system,
                    link.target_component,
                    pid,
                    float(self._set_value),
                    mavlink.MAV_PARAM_TYPE_INT32,
                )
            )

    def timeout_message(self) -> str:
        what = "PARAM_SET" if self._set_value is not None else "PARAM_REQUEST_READ"
        return f"no PARAM_VALUE for {self.param} after {self.tries} tries of {what}"

    def on_message(self, link: Link, msg) -> None:
        if msg.get_type() != "PARAM_VALUE":
            return
        pid = msg.param_id
        if isinstance(pid, bytes):
            pid = pid.decode("ascii", "replace")
        if pid.rstrip("\x00") != self.param:
            return
        if not math.isfinite(msg.param_value):
            self.fail(f"autopilot reported {self.param} = {msg.param_value}")
            return
        self.value = int(round(msg.param_value))
        if self.value & self.mask == self.mask:
            self.done()
        elif self._set_value is None:
            self._set_value = self.value | self.mask
            self._send(link)
        else:
            self.fail(
                f"autopilot kept {self.param} = {self.value} after PARAM_SET {self._set_value} "
                f"(bits {self.mask} not set)"
            )


class Link:
    """The companion's side of the MAVLink connection. See the module docstring."""

    def __init__(
        self,
        conn,
        *,
        baud: int = 57600,
        sysid: int = 0,
        heartbeat_hz: float = 1.0,
        link_timeout_s: float = 3.0,
        streams: dict[int, float] | None = None,
        clock: Callable[[], float] = time.monotonic,
        on_send: Callable[[float, object], None] | None = None,
        on_recv: Callable[[float, object], None] | None = None,
        request_streams: bool = True,
    ):
        """``sysid``: the vehicle's system id (0 = adopt the first autopilot heard).

        ``streams``: message id -> rate (Hz) requested with SET_MESSAGE_INTERVAL after every (re)connect.
        ``on_send``/``on_recv``: called with (autopilot time s, message) for logging.
        """
        self.mav = open_connection(conn, baud=baud, source_system=sysid or 1)
        if hasattr(self.mav, "mav"):
            self.mav.mav.srcComponent = COMPANION_COMPONENT
        self.sysid_wanted = sysid
        self.heartbeat_period = 1.0 / heartbeat_hz
        self.link_timeout_s = link_timeout_s
        self.streams = (
            dict(streams)
            if streams is not None
            else {
                mavlink.MAVLINK_MSG_ID_ATTITUDE: 100.0,
                mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 100.0,
                mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR: 100.0,
            }
        )
        self.optional_streams = {mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0}
        self.request_streams = request_streams
        self.clock = clock
        self.on_send = on_send
        self.on_recv = on_recv

        self.state = "connecting"  # connecting | waiting_autopilot | connected | link_lost
        self.flavor: Flavor | None = None
        self.target_system = sysid or 1
        self.target_component = 1
        self.autopilot_type: int | None = None
        self.custom_mode: int | None = None
        self.base_mode = 0
        self.system_status = 0
        self.landed_state: int | None = None
        self.t: float | None = None  # latest autopilot time (s)
        self.generation = 0  # +1 on every (re)initialisation: first heartbeat, reboot
        self.reboots = 0
        self.counters = {"in": 0, "out": 0, "bad_data": 0, "heartbeats": 0, "link_lost": 0}
        self.events: list[tuple[float, str]] = []
        self.interval_ops: list[Op] = []
        self.last_statustext = ""
        self.statustext_seq = 0
        self._st_chunks: dict[int, list[str]] = {}

        self._ops: list[Op] = []
        self._last_type_t: dict[str, float] = {}
        self._last_hb_clock: float | None = None
        self._last_own_hb_t: float | None = None
        self._last_own_hb_clock: float | None = None
        self._closed = False
        self.send_heartbeat()
        self.state = "waiting_autopilot"

    # --- identity ------------------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> str:
        if self.custom_mode is None or self.flavor is None:
            return "UNKNOWN"
        return encode.mode_name(self.flavor, self.custom_mode)

    def in_mode(self, name: str) -> bool:
        return (
            self.flavor is not None
            and self.custom_mode is not None
            and encode.mode_matches(self.flavor, self.custom_mode, name)
        )

    def intent_mode(self, intent: str) -> str:
        """The flavor's mode for ``"offboard"``, ``"hold"`` or ``"land"``."""
        return encode.INTENT_MODES[self.flavor or Flavor.GENERIC][intent]

    def is_autopilot(self, msg) -> bool:
        """Whether ``msg`` comes from the autopilot we talk to (after the first heartbeat)."""
        return (
            self.flavor is not None
            and msg.get_srcSystem() == self.target_system
            and msg.get_srcComponent() == self.target_component
        )

    def _is_autopilot_heartbeat(self, msg) -> bool:
        if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID or msg.type in _NOT_AUTOPILOT_TYPES:
            return False
        if self.flavor is not None:
            return self.is_autopilot(msg)
        return not self.sysid_wanted or msg.get_srcSystem() == self.sysid_wanted

    def event(self, text: str, level: int = logging.INFO) -> None:
        log.log(level, "%s", text)
        self.events.append((self.t or 0.0, text))

    def pop_events(self) -> list[tuple[float, str]]:
        ev, self.events = self.events, []
        return ev

    # --- I/O -------------------------------------------------------------------------------------
    def send(self, msg) -> None:
        if self._closed:
            return
        self.mav.mav.send(msg)
        self.counters["out"] += 1
        if self.on_send is not None:
            self.on_send(self.t or 0.0, msg)

    def send_heartbeat(self) -> None:
        self.send(
            mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                mavlink.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mavlink.MAV_STATE_ACTIVE,
                3,
            )
        )
        self._last_own_hb_t = self.t
        self._last_own_hb_clock = self.clock()

    def send_timesync(self, t: float) -> None:
        """A TIMESYNC request (tc1 = 0) stamped ts1 = ``t`` in ns: our clock is the autopilot's time."""
        self.send(mavlink.MAVLink_timesync_message(0, int(round(t * 1000.0)) * 1_000_000))

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        """STATUSTEXT in <= 50-character chunks (MAVLink 2 chunk ids for multi-part text)."""
        chunks = encode.statustext_chunks(text)
        msg_id = (self.counters["out"] % 255) + 1 if len(chunks) > 1 else 0
        for i, chunk in enumerate(chunks):
            self.send(mavlink.MAVLink_statustext_message(severity, chunk, msg_id, i))

    def poll(self, max_messages: int = 100000) -> list:
        """Read every pending message (non-blocking); returns them (BAD_DATA excluded)."""
        out = []
        while len(out) < max_messages and not self._closed:
            try:
                msg = self.mav.recv_msg()
            except Exception as e:  # a broken socket / serial read: counted, the loop goes on
                self.counters["bad_data"] += 1
                log.warning("link read failed: %s", e)
                break
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA":
                self.counters["bad_data"] += 1
                continue
            self.counters["in"] += 1
            self._handle(msg)
            out.append(msg)
        self.tick()
        return out

    def handle(self, msg) -> None:
        """Process one message that arrived by other means (replay)."""
        self.counters["in"] += 1
        self._handle(msg)

    def _handle(self, msg) -> None:
        mtype = msg.get_type()
        if mtype == "HEARTBEAT":
            self._on_heartbeat(msg)
        elif self.flavor is not None and self.is_autopilot(msg):
            if mtype in _TIMED_TYPES and hasattr(msg, "time_boot_ms"):
                self._on_time(mtype, msg.time_boot_ms / 1000.0)
            elif mtype == "EXTENDED_SYS_STATE":
                self.landed_state = msg.landed_state
            elif mtype == "STATUSTEXT":
                self._on_statustext(msg)
        if self.on_recv is not None:
            self.on_recv(self.t or 0.0, msg)
        for op in list(self._ops):
            if op.started and op.pending:
                op.on_message(self, msg)
        self._start_ops()

    def _on_heartbeat(self, msg) -> None:
        if not self._is_autopilot_heartbeat(msg):
            return
        self.counters["heartbeats"] += 1
        self._last_hb_clock = self.clock()
        first = self.flavor is None
        if first:
            self.flavor = encode.flavor_of(msg.autopilot)
            self.target_system = msg.get_srcSystem()
            self.target_component = msg.get_srcComponent()
            self.autopilot_type = msg.type
            self.mav.mav.srcSystem = self.target_system  # we are part of the vehicle: its sysid
            self.mav.target_system = self.target_system
            self.mav.target_component = self.target_component
        old_mode, old_armed = self.custom_mode, self.armed
        self.custom_mode, self.base_mode, self.system_status = (
            msg.custom_mode,
            msg.base_mode,
            msg.system_status,
        )
        if first:
            self.event(
                f"autopilot {self.target_system}/{self.target_component}: {self.flavor.value}, "
                f"mode {self.mode}, {'armed' if self.armed else 'disarmed'}"
            )
            self._init()
        else:
            if self.state == "link_lost":
                self.state = "connected"
                self.event("link regained")
            if old_mode != self.custom_mode:
                self.event(f"autopilot mode {self.mode}")
            if old_armed != self.armed:
                self.event("autopilot armed" if self.armed else "autopilot disarmed")
        for op in list(self._ops):
            if op.started and op.pending:
                op.on_heartbeat(self)

    def _on_statustext(self, msg) -> None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode("ascii", "replace")
        text = text.rstrip("\x00")
        if msg.id:  # a multi-chunk text: a chunk shorter than 50 ends it
            parts = self._st_chunks.setdefault(msg.id, [])
            parts.append(text)
            if len(text) >= 50:
                return
            text = "".join(self._st_chunks.pop(msg.id))
        self.last_statustext = text
        self.statustext_seq += 1
        self.event(f"autopilot says: {text}")

    def _on_time(self, mtype: str, t: float) -> None:
        prev = self._last_type_t.get(mtype)
        if prev is not None and t < prev - REBOOT_BACKSTEP_S:
            self.reboots += 1
            self.event(
                f"autopilot reboot: {mtype} time_boot_ms went back {prev:.3f} s -> {t:.3f} s", logging.WARNING
            )
            self._last_type_t.clear()
            self.t = t
            self._last_own_hb_t = None
            self.landed_state = None
            self._init()
        self._last_type_t[mtype] = t
        if self.t is None or t > self.t:
            self.t = t

    def _init(self) -> None:
        """(Re)initialise after the first heartbeat or a reboot: request the streams again."""
        self.generation += 1
        self.state = "connected"
        self._ops = [op for op in self._ops if op.pending and op not in self.interval_ops]
        self.interval_ops = []
        if self.request_streams:
            for msgid, hz in self.streams.items():
                self.interval_ops.append(self.submit(self._interval_op(msgid, hz, required=True)))
            for msgid, hz in self.optional_streams.items():
                self.interval_ops.append(self.submit(self._interval_op(msgid, hz, required=False)))

    @staticmethod
    def _interval_op(msgid: int, hz: float, required: bool) -> CommandOp:
        name = mavlink.mavlink_map[msgid].msgname if msgid in mavlink.mavlink_map else str(msgid)
        us = 1e6 / hz if hz > 0 else -1.0
        # Retry until acked: the autopilot may not be ready to stream right after boot.
        return CommandOp(
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
            (msgid, us),
            name=f"stream {name} at {hz:g} Hz",
            max_tries=None if required else 5,
            accept_any=not required,
            retry_results=(
                mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
                mavlink.MAV_RESULT_FAILED,
                mavlink.MAV_RESULT_DENIED,
                mavlink.MAV_RESULT_UNSUPPORTED,
            ),
        )

    @property
    def streams_ready(self) -> bool:
        return all(op.ok for op in self.interval_ops if not getattr(op, "accept_any", False))

    def tick(self) -> None:
        """Own heartbeat (1 Hz of autopilot time) and link-loss detection (local monotonic clock)."""
        now = self.clock()
        if self.t is not None:
            if self._last_own_hb_t is None or self.t - self._last_own_hb_t >= self.heartbeat_period:
                self.send_heartbeat()
        elif self._last_own_hb_clock is None or now - self._last_own_hb_clock >= self.heartbeat_period:
            self.send_heartbeat()  # no autopilot time yet (or just rebooted)
        if (
            self.state == "connected"
            and self._last_hb_clock is not None
            and now - self._last_hb_clock > self.link_timeout_s
        ):
            self.state = "link_lost"
            self.counters["link_lost"] += 1
            self.event(
                f"link lost: no autopilot heartbeat for {now - self._last_hb_clock:.1f} s", logging.WARNING
            )

    # --- operations -------------------------------------------------------------------------------
    def submit(self, op: Op) -> Op:
        """Queue an operation; it starts when no other op with the same key is in flight."""
        self._ops.append(op)
        self._start_ops()
        return op

    def _start_ops(self) -> None:
        if self.flavor is None:
            return
        busy = {op.key() for op in self._ops if op.started and op.pending}
        for op in self._ops:
            if not op.started and op.key() not in busy:
                busy.add(op.key())
                op.start(self)
        self._ops = [op for op in self._ops if op.pending]

    def command(self, command: int, *params, name: str | None = None, **kw) -> CommandOp:
        return self.submit(CommandOp(command, params, name=name, **kw))

    def set_mode(self, mode: str) -> ModeOp:
        """Switch flight mode by name (``GUIDED``, ``LOITER``, ``OFFBOARD``, ``AUTO.LOITER`` ...)."""
        if self.flavor is None:
            raise LinkError("no autopilot yet: cannot set a mode")
        return self.submit(ModeOp(self.flavor, mode))

    def arm(self) -> ArmOp:
        return self.submit(ArmOp(True))

    def disarm(self) -> ArmOp:
        return self.submit(ArmOp(False))

    def takeoff(self, alt_m: float) -> CommandOp:
        """NAV_TAKEOFF to ``alt_m`` above home (ArduPilot GUIDED)."""
        return self.submit(
            CommandOp(
                mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, 0, 0, alt_m), name=f"takeoff to {alt_m:g} m"
            )
        )

    def ensure_param_bits(self, param: str, mask: int) -> ParamBitOp:
        return self.submit(ParamBitOp(param, mask))

    def wait(self, op: Op, timeout_s: float = 10.0, sleep_s: float = 0.01) -> Op:
        """Block until ``op`` is no longer pending (or ``timeout_s`` of local time); for scripts."""
        end = time.monotonic() + timeout_s
        while op.pending and time.monotonic() < end:
            if not self.poll():
                time.sleep(sleep_s)
        return op

    # --- setpoints ---------------------------------------------------------------------------------
    def send_position_target(self, t: float, alt: float, climb: float, vx: float, x: float, y: float = 0.0):
        msg = encode.position_target(
            self.flavor or Flavor.GENERIC, t, self.target_system, self.target_component, alt, climb, vx, x, y
        )
        self.send(msg)
        return msg

    def send_attitude_target(
        self,
        t: float,
        pitch: float,
        thrust_n: float,
        thrust_max_n: float,
        yaw: float = 0.0,
        clamp: bool = True,
    ):
        msg = encode.attitude_target(
            t, self.target_system, self.target_component, pitch, thrust_n, thrust_max_n, yaw, clamp
        )
        self.send(msg)
        return msg

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.mav.close()
        except Exception as e:  # closing a dead socket must not hide the real error
            log.debug("close: %s", e)


def describe_result(op: Op) -> str:
    return f"{op.name}: {op.state}" + (f" ({op.error})" if op.error else "")


__all__ = [
    "Link",
    "LinkError",
    "Op",
    "CommandOp",
    "ModeOp",
    "ArmOp",
    "ParamBitOp",
    "open_connection",
    "COMPANION_COMPONENT",
    "result_name",
]

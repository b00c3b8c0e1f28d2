"""The MAVLink connection: open, send, receive, the own heartbeat, link loss.

Only link loss uses the local monotonic clock (when the link is gone, so is autopilot time), stretched
for an autopilot whose clock runs slower than ours (:meth:`Connection.link_timeout`); the own heartbeat is
paced by autopilot time once there is one. On a serial link the bulk messages (STATUSTEXT, parameter
requests) wait for room in the wire's budget (:class:`TxPacer`), as an autopilot's telemetry does.
"""

from __future__ import annotations

import enum
import logging
import os
import time
from collections import deque
from collections.abc import Callable, Iterator

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from companion.link.fastdecode import fast_decode_frames  # noqa: E402

log = logging.getLogger(__name__)
mavlink = mavutil.mavlink

COMPANION_COMPONENT = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
# the control streams, one frame a datagram at 100 Hz: past pymavlink's byte parser (link.fastdecode)
FAST_IDS = (
    mavlink.MAVLINK_MSG_ID_ATTITUDE,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR,
)


class LinkError(RuntimeError):
    """The connection cannot be opened or used."""


class LinkState(enum.StrEnum):
    CONNECTING = "connecting"
    WAITING_AUTOPILOT = "waiting_autopilot"
    CONNECTED = "connected"
    LINK_LOST = "link_lost"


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


def is_datagram_link(mav) -> bool:
    """Whether ``mav`` delivers whole datagrams (UDP, the in-memory pipe): a MAVLink frame never spans two,
    so each one is parsed on its own. Serial and TCP are byte streams: a frame may arrive in pieces."""
    return isinstance(mav, mavutil.mavudp) or getattr(mav, "datagrams", False)


def parse_datagram(mav, data: bytes) -> list:
    """Every message (BAD_DATA included) in one datagram, parsed by pymavlink's parser from a fresh state:
    an unfinished frame left over from garbage before it cannot swallow the frames of the next datagram.
    What is left unparsed at the end (a frame cut short, a garbage header) comes back as one BAD_DATA."""
    parser = mav.mav
    _reset_parser(parser)
    out = parser.parse_buffer(data) or []
    left = parser.buf_len()
    if left:
        out.append(
            mavlink.MAVLink_bad_data(parser.buf[parser.buf_index :], "frame cut short at datagram end")
        )
        parser.total_receive_errors += 1
    _reset_parser(parser)
    return out


def _reset_parser(parser) -> None:
    """pymavlink's parse state as a new ``MAVLink`` object has it (its buffer and the length it expects)."""
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False


# Messages that may wait for room on a slow serial link: text and parameter traffic, sent in bursts (a
# config summary is 11 STATUSTEXT chunks, the hold choice's checks 9 parameter reads) that overflow a
# 57600-baud radio's buffer. Setpoints, heartbeats, commands and TIMESYNC (its round trip is measured)
# go at once, always.
BULK_TYPES = frozenset({"STATUSTEXT", "PARAM_REQUEST_READ", "PARAM_REQUEST_LIST"})
BITS_PER_BYTE = 10  # 8N1
BULK_BACKLOG_B = 128  # a bulk message goes only while the wire's backlog is at most this (5760 B/s: 22 ms)
WIRE_MARGIN = 0.95  # of baud/10 bytes a second: the budget assumes a slightly slower wire


class TxPacer:
    """The bytes written to a serial wire and not yet carried, modelled at ``rate_Bps``: ``room()`` says
    whether a bulk message may go now (the backlog is at most ``BULK_BACKLOG_B``), ``account(n)`` adds
    what was written. A UART or a radio with a full buffer drops whole frames; ArduPilot sends a message
    only when its port has the payload space (``HAVE_PAYLOAD_SPACE``) -- this is the companion's same rule
    for what can wait."""

    def __init__(self, rate_Bps: float, clock: Callable[[], float]):
        self.rate = rate_Bps
        self.clock = clock
        self.backlog = 0.0
        self._t: float | None = None
        self.queue: deque = deque()

    def _drain(self) -> None:
        now = self.clock()
        if self._t is not None:
            self.backlog = max(0.0, self.backlog - self.rate * (now - self._t))
        self._t = now

    def room(self) -> bool:
        self._drain()
        return self.backlog <= BULK_BACKLOG_B

    def account(self, n: int) -> None:
        self._drain()
        self.backlog += n


MIN_CLOCK_RATE = 0.1  # the slowest autopilot clock the link timeout stretches for (autopilot s per local s)


class Connection:
    """Bytes in and out, counted; the own heartbeat; link loss. Knows nothing about the autopilot's state."""

    def __init__(
        self,
        conn,
        *,
        baud: int = 57600,
        sysid: int | None = 0,
        heartbeat_hz: float = 1.0,
        link_timeout_s: float = 3.0,
        clock: Callable[[], float] = time.monotonic,
        on_send: Callable[[float, object], None] | None = None,
        event=None,
        autopilot_time: Callable[[], float | None] = lambda: None,
        autopilot_rate: Callable[[], float | None] = lambda: None,
    ):
        self.mav = open_connection(conn, baud=baud, source_system=sysid or 1)
        if hasattr(self.mav, "mav"):
            self.mav.mav.srcComponent = COMPANION_COMPONENT
        self.heartbeat_period = 1.0 / heartbeat_hz
        self.link_timeout_s = link_timeout_s
        self.clock = clock
        self.on_send = on_send
        self._event = event or (lambda text, level=logging.INFO: None)
        self.state = LinkState.CONNECTING
        self.counters = {"in": 0, "out": 0, "bad_data": 0, "heartbeats": 0, "link_lost": 0}
        self.datagrams = is_datagram_link(self.mav)
        self.pacer = (
            TxPacer(baud / BITS_PER_BYTE * WIRE_MARGIN, clock)
            if isinstance(self.mav, mavutil.mavserial)
            else None
        )
        self._parsed: deque = deque()  # messages of the datagram being read, not yet handed over
        self._autopilot_time = autopilot_time
        self._autopilot_rate = autopilot_rate
        self._last_hb_clock: float | None = None
        self._last_own_hb_t: float | None = None
        self._last_own_hb_clock: float | None = None
        self.closed = False

    @property
    def t(self) -> float | None:
        """The latest autopilot time (s): stamps what is sent, paces the own heartbeat."""
        return self._autopilot_time()

    def adopt(self, target_system: int, target_component: int) -> None:
        """We are part of the vehicle: its system id is ours."""
        self.mav.mav.srcSystem = target_system
        self.mav.target_system = target_system
        self.mav.target_component = target_component

    # --- out ---------------------------------------------------------------------------------------
    def send(self, msg) -> None:
        """Write ``msg`` now; on a serial link a bulk message (``BULK_TYPES``) waits, in order, for room."""
        if self.closed:
            return
        if self.pacer is not None and msg.get_type() in BULK_TYPES:
            self.pacer.queue.append(msg)
            self.flush()
            return
        self._write(msg)

    def flush(self, everything: bool = False) -> None:
        """Write the waiting bulk messages that fit the wire now (``everything``: all of them)."""
        p = self.pacer
        while p is not None and p.queue and (everything or p.room()):
            self._write(p.queue.popleft())

    def _write(self, msg) -> None:
        self.mav.mav.send(msg)
        self.counters["out"] += 1
        if self.pacer is not None:
            self.pacer.account(len(msg.get_msgbuf()))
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

    # --- in ----------------------------------------------------------------------------------------
    def _next(self):
        """The next message read (or None): a byte stream through pymavlink's ``recv_msg``; a datagram link
        one datagram at a time, each parsed on its own (:func:`parse_datagram`)."""
        if not self.datagrams:
            return self.mav.recv_msg()
        while not self._parsed:
            self.mav.pre_message()
            data = self.mav.recv()
            if not data:
                return None
            if self.mav.first_byte:
                self.mav.auto_mavlink_version(data)
            msgs = fast_decode_frames(self.mav.mav, data, FAST_IDS)
            if msgs is not None:  # the 100 Hz streams, one or more whole frames a datagram
                if len(msgs) == 1:
                    self.mav.post_message(msgs[0])
                    return msgs[0]
            else:
                msgs = parse_datagram(self.mav, data)
            for msg in msgs:
                self.mav.post_message(msg)
                self._parsed.append(msg)
        return self._parsed.popleft()

    def receive(self, max_messages: int) -> Iterator:
        """Every pending message (non-blocking, at most ``max_messages``), counted; BAD_DATA and read
        errors counted and skipped."""
        n = 0
        while n < max_messages and not self.closed:
            try:
                msg = self._next()
            except Exception as e:  # a broken socket / serial read: counted, the loop goes on
                self.counters["bad_data"] += 1
                log.warning("link read failed: %s", e)
                return
            if msg is None:
                return
            n += 1
            if msg.get_type() == "BAD_DATA":
                self.counters["bad_data"] += 1
                continue
            self.counters["in"] += 1
            yield msg

    def on_autopilot_heartbeat(self) -> bool:
        """An autopilot heartbeat arrived; True if it ends a link loss."""
        self.counters["heartbeats"] += 1
        self._last_hb_clock = self.clock()
        if self.state == LinkState.LINK_LOST:
            self.state = LinkState.CONNECTED
            return True
        return False

    def rebooted(self) -> None:
        self._last_own_hb_t = None

    def tick(self) -> None:
        """Own heartbeat (1 Hz of autopilot time) and link-loss detection (local monotonic clock, stretched
        for an autopilot whose clock runs slow: :meth:`link_timeout`)."""
        self.flush()
        now = self.clock()
        if self.t is not None:
            if self._last_own_hb_t is None or self.t - self._last_own_hb_t >= self.heartbeat_period:
                self.send_heartbeat()
        elif self._last_own_hb_clock is None or now - self._last_own_hb_clock >= self.heartbeat_period:
            self.send_heartbeat()  # no autopilot time yet (or just rebooted)
        if self.state != LinkState.CONNECTED or self._last_hb_clock is None:
            return
        silent, timeout = now - self._last_hb_clock, self.link_timeout(self._autopilot_rate())
        if silent > timeout:
            self.state = LinkState.LINK_LOST
            self.counters["link_lost"] += 1
            self._event(f"link lost: no autopilot heartbeat for {silent:.1f} s", logging.WARNING)

    def link_timeout(self, rate: float | None) -> float:
        """Local seconds without an autopilot heartbeat that make a lost link: ``link_timeout_s``, or as
        many of the autopilot's own seconds when its clock runs slower than ours (``rate``, autopilot s
        per local s, fitted by :class:`companion.link.clock.AutopilotClock`; a SITL at 0.3x real time
        beats every 3.3 s), floored at ``MIN_CLOCK_RATE``. Never shorter: at 2x a heartbeat every 0.5 s
        still has the local timeout -- link loss is the link's, staleness the autopilot time's."""
        if rate is None or rate >= 1.0:
            return self.link_timeout_s
        return self.link_timeout_s / max(rate, MIN_CLOCK_RATE)

    def close(self) -> None:
        if self.closed:
            return
        try:
            self.flush(everything=True)  # nothing said is lost: what waited goes before the port closes
        except Exception as e:  # a dead port
            log.debug("flush at close: %s", e)
        self.closed = True
        try:
            self.mav.close()
        except Exception as e:  # closing a dead socket must not hide the real error
            log.debug("close: %s", e)


__all__ = [
    "COMPANION_COMPONENT",
    "Connection",
    "LinkError",
    "LinkState",
    "TxPacer",
    "is_datagram_link",
    "open_connection",
    "parse_datagram",
]

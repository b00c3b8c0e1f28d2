"""The byte budget of a serial link: what the companion's streams need against what the baud carries.

A UART with 8N1 framing moves 10 bits per byte, so ``baud / 10`` bytes per second in each direction.
A MAVLink 2 frame is 10 header bytes + payload + 2 CRC bytes (+ 13 when signed); pymavlink trims
trailing zero bytes of the payload, so the full payload size is the upper bound used here.

Inbound (autopilot -> companion) the companion needs ATTITUDE, LOCAL_POSITION_NED and DISTANCE_SENSOR
at the control rate ``stream_hz`` plus the HEARTBEAT, EXTENDED_SYS_STATE and RC_CHANNELS; outbound it sends
one setpoint per control cycle plus its HEARTBEAT. 57600 baud (5760 B/s) cannot carry 100 Hz of either.

What a stream's rate says depends on its source: the state streams (``STATE_STREAMS``: the control loop
runs on them) come from the autopilot at the rate asked, so one slower than asked is the link (or a
rate cap); DISTANCE_SENSOR comes at the rangefinder's own rate (PX4 SIH: 50 Hz whatever is asked), so it
is judged against what the sensor gives and what the map needs, never as a link fault (:class:`RateWatch`,
``companion.check``).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as _mav  # noqa: E402

FRAME_OVERHEAD = 12  # MAVLink 2 header (10) + CRC (2), unsigned
SIGNATURE_BYTES = 13
BITS_PER_BYTE = 10  # 8N1: start + 8 data + stop
USABLE = 0.8  # plan for at most this fraction of the raw budget (bursts, the autopilot's own traffic)

# Messages per control cycle in (the control streams, all asked at stream_hz) and their fixed-rate companions.
CONTROL_STREAMS = ("ATTITUDE", "LOCAL_POSITION_NED", "DISTANCE_SENSOR")
STATE_STREAMS = ("ATTITUDE", "LOCAL_POSITION_NED")  # the autopilot's: at the rate asked, or the link is slow
SENSOR_STREAM = "DISTANCE_SENSOR"  # the rangefinder's: at the sensor's own rate
SLOW_IN = {"HEARTBEAT": 1.0, "EXTENDED_SYS_STATE": 2.0, "RC_CHANNELS": 1.0}  # Hz (RC: companion.handover)
SETPOINT = {"attitude": "SET_ATTITUDE_TARGET", "position": "SET_POSITION_TARGET_LOCAL_NED"}
SLOW_OUT = {"HEARTBEAT": 1.0}


def frame_bytes(msg_type: str, signed: bool = False) -> int:
    """Largest MAVLink 2 frame of ``msg_type`` (e.g. ``"ATTITUDE"`` -> 40)."""
    cls = getattr(_mav, f"MAVLink_{msg_type.lower()}_message")
    return cls.unpacker.size + FRAME_OVERHEAD + (SIGNATURE_BYTES if signed else 0)


def is_serial(conn: str) -> bool:
    """A serial device rather than a network/file connection string."""
    return not re.match(r"^(udpin|udpout|udp|udpbcast|tcp|tcpin|pipe):", conn or "") and conn.startswith(
        ("/dev/", "COM", "com", "serial:")
    )


@dataclass(frozen=True)
class Budget:
    baud: int
    stream_hz: float
    mode: str
    need_in: float  # B/s, autopilot -> companion
    need_out: float  # B/s, companion -> autopilot
    capacity: float  # B/s, each direction

    @property
    def fits(self) -> bool:
        return max(self.need_in, self.need_out) <= USABLE * self.capacity

    @property
    def max_stream_hz(self) -> float:
        """The highest control rate whose traffic fits in ``USABLE`` of the link, Hz (whole Hz)."""
        per_in = sum(frame_bytes(t) for t in CONTROL_STREAMS)
        per_out = frame_bytes(SETPOINT[self.mode])
        fixed_in = sum(frame_bytes(t) * hz for t, hz in SLOW_IN.items())
        fixed_out = sum(frame_bytes(t) * hz for t, hz in SLOW_OUT.items())
        room = USABLE * self.capacity
        hz = min((room - fixed_in) / per_in, (room - fixed_out) / per_out)
        return max(0.0, float(math.floor(hz)))

    def describe(self) -> str:
        return (
            f"{self.baud} baud carries {self.capacity:.0f} B/s each way; {self.stream_hz:g} Hz control "
            f"({self.mode} mode) needs {self.need_in:.0f} B/s in and {self.need_out:.0f} B/s out "
            f"(plan for <= {USABLE:.0%}: {USABLE * self.capacity:.0f} B/s)"
        )


def budget(baud: int, stream_hz: float, mode: str = "attitude") -> Budget:
    """What ``stream_hz`` of control needs on a ``baud`` serial link."""
    need_in = stream_hz * sum(frame_bytes(t) for t in CONTROL_STREAMS)
    need_in += sum(frame_bytes(t) * hz for t, hz in SLOW_IN.items())
    need_out = stream_hz * frame_bytes(SETPOINT[mode]) + sum(
        frame_bytes(t) * hz for t, hz in SLOW_OUT.items()
    )
    return Budget(baud, stream_hz, mode, need_in, need_out, baud / BITS_PER_BYTE)


class RateWatch:
    """Says when a stream arrives slower than its source gives it (a slow or lossy link, a slowed sensor),
    from message counts.

    ``update(t, counts)`` with the autopilot time (s) and the running count of each stream's messages
    returns the warnings due, judged over the last ``window_s`` of autopilot time, each stream at most
    once every ``repeat_s``:

    * a state stream (``STATE_STREAMS``) below ``tolerance`` of ``stream_hz``: "link too slow";
    * DISTANCE_SENSOR below ``tolerance`` of the best rate it has given over a window so far: "rangefinder
      slowed" -- a sensor that gives 50 Hz of the 100 asked is not a fault; one that gave 50 and now gives
      20 is. Not said while a state stream is slow too (then it is the link, already said).

    A count that goes back (the pipeline was re-initialised) restarts the window.
    """

    def __init__(
        self, stream_hz: float, window_s: float = 2.0, tolerance: float = 0.8, repeat_s: float = 30.0
    ):
        self.stream_hz = stream_hz
        self.window_s = window_s
        self.tolerance = tolerance
        self.repeat_s = repeat_s
        self.sensor_best_hz = 0.0  # the rangefinder's best window rate so far
        self._start: tuple[float, dict[str, int]] | None = None
        self._said: dict[str, float] = {}

    def _due(self, name: str, t: float) -> bool:
        last = self._said.get(name)
        if last is None or t - last >= self.repeat_s:
            self._said[name] = t
            return True
        return False

    def update(self, t: float | None, counts: dict[str, int]) -> list[str]:
        if t is None:
            return []
        if (
            self._start is None
            or t < self._start[0]
            or any(counts.get(k, 0) < v for k, v in self._start[1].items())
        ):
            self._start = (t, dict(counts))
            return []
        t0, c0 = self._start
        if t - t0 < self.window_s:
            return []
        hz = {name: (counts.get(name, 0) - c0.get(name, 0)) / (t - t0) for name in CONTROL_STREAMS}
        out = []
        link_slow = False
        for name in STATE_STREAMS:
            if hz[name] < self.tolerance * self.stream_hz:
                link_slow = True
                if self._due(name, t):
                    out.append(
                        f"link too slow: {name} at {hz[name]:.1f} Hz of the {self.stream_hz:g} Hz asked "
                        f"(a slow or lossy link, or the autopilot caps the rate)"
                    )
        sensor, best = hz[SENSOR_STREAM], self.sensor_best_hz
        if sensor < self.tolerance * best and not link_slow and self._due(SENSOR_STREAM, t):
            out.append(
                f"rangefinder slowed: {SENSOR_STREAM} at {sensor:.1f} Hz, it gave {best:.1f} Hz "
                f"(the sensor, or its connection to the autopilot; the link carries the state streams)"
            )
        self.sensor_best_hz = max(best, sensor)
        self._start = (t, dict(counts))
        return out


__all__ = [
    "Budget",
    "RateWatch",
    "budget",
    "frame_bytes",
    "is_serial",
    "CONTROL_STREAMS",
    "SENSOR_STREAM",
    "STATE_STREAMS",
    "USABLE",
]

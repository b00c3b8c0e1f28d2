"""Lockstep with a companion in another process: advance a control period only once it was answered.

The SITL stamps every LOCAL_POSITION_NED with its time_boot_ms (``reported``); an *answer* is a setpoint
stamped at (or after) that time, or the TIMESYNC tick of ``companion run --lockstep`` (a request whose
ts1 is that time in whole ms, sent when no setpoint is due). ``note`` classifies each incoming message,
``wait`` blocks until the latest report is answered or a timeout passes. While nobody answers (take-off,
a GCS alone), three timeouts in a row make the SITL free-run, paced at ``free_run_speedup`` x wall time,
until an answer arrives again.
"""

from __future__ import annotations

import math
import time

from sitl import links as links_mod
from sitl.autopilot import protocol as P
from sitl.clock import Pacer

FREE_RUN_AFTER = 3  # consecutive timeouts before free-running
FREE_RUN_SPEEDUP = 4.0  # x wall clock, default free-run pace (no setpoint stream): slow enough for a
# companion in another process to keep up under load (nothing but setpoints re-synchronises it)
STREAMING_WALL_S = 0.5  # s wall: a setpoint received this recently means a companion is in the loop
NS_PER_MS = 1_000_000
_SETPOINT_IDS = frozenset((P.MSG_SET_POSITION_TARGET_LOCAL_NED, P.MSG_SET_ATTITUDE_TARGET))


class Lockstep:
    """The answer bookkeeping of one simulator (kept even without lockstep: it costs nothing)."""

    def __init__(self, timeout_s: float, free_run_speedup: float, wall=time.monotonic, sleep=time.sleep):
        self.timeout_s = timeout_s
        self._wall = wall
        self.free_pacer = Pacer(free_run_speedup, wall=wall, sleep=sleep)
        self.await_ms = -1  # time_boot_ms of the last LOCAL_POSITION_NED sent
        self.answered_ms = -1  # time_boot_ms of the newest answer received
        self.got_answer = False  # an answer arrived in this period
        self.timeouts_in_row = 0
        self.timeouts = 0  # every timeout so far
        self.free_running = False
        self.waiting = False  # blocked waiting for the answer (a SIGTERM may interrupt the wait itself)
        self._setpoint_wall = -math.inf  # wall() of the last answer received

    def reported(self, ms: int) -> None:
        """A LOCAL_POSITION_NED stamped ``ms`` went out: a setpoint this new answers it."""
        self.await_ms = ms

    def note(self, msg) -> bool:
        """Whether ``msg`` (already handled by the autopilot) answers a report; records it if so.

        A setpoint stamped 0 (a client that does not stamp) answers the latest report. A GCS's own clock in
        TIMESYNC is ignored: stamps from the future (or not whole ms) would release periods nobody answered.
        """
        mid = msg.get_msgId()
        if mid in _SETPOINT_IDS:
            ms = msg.time_boot_ms
            ms = ms if ms > 0 else self.await_ms
        elif mid == P.MSG_TIMESYNC and msg.tc1 == 0 and msg.ts1 % NS_PER_MS == 0:
            ms = msg.ts1 // NS_PER_MS
            if ms > self.await_ms:
                return False
        else:
            return False
        self._setpoint_wall = self._wall()
        self.answered_ms = max(self.answered_ms, ms)
        return True

    def wait(self, t: float, links, handle_input) -> None:
        """Block until an answer stamped at (or after) the last report arrives (see the module docstring).

        Matching the answer's time_boot_ms, not just "some input", keeps a companion that fell behind
        (e.g. after a free-running take-off) from being answered with its own stale replies. While a
        companion streams, the SITL never runs ahead of it by more than one timeout per period.
        ``handle_input(t)`` drains the links (and calls ``note``); it returns whether an answer came.
        """
        if self.answered_ms >= self.await_ms:
            return
        # A companion that is sending setpoints at all is in the loop, even if its stamps lag (it is
        # working through a backlog): never free-run ahead of it, or it would never catch up.
        streaming = self._wall() - self._setpoint_wall < STREAMING_WALL_S
        if streaming:
            self.free_running = False
        elif self.timeouts_in_row >= FREE_RUN_AFTER:
            if not self.got_answer:
                if not self.free_running:
                    self.free_running = True
                    self.free_pacer.reset(t)
                self.free_pacer.wait_until(t)
                return
            self.timeouts_in_row = 0
            self.free_running = False
        deadline = self._wall() + self.timeout_s
        while True:
            remaining = deadline - self._wall()
            self.waiting = True
            try:
                readable = remaining > 0 and links_mod.wait_readable(links, remaining)
            finally:
                self.waiting = False
            if not readable:
                self.timeouts_in_row += 1
                self.timeouts += 1
                return
            self.got_answer = handle_input(t) or self.got_answer
            if self.answered_ms >= self.await_ms:
                self.timeouts_in_row = 0
                return

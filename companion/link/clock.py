"""Autopilot time now, from the local clock: how old a message is when the companion acts on it.

Every message stamped with ``time_boot_ms`` gives one sample of the offset between the autopilot's
clock and the local one, ``t_autopilot - t_local`` at arrival; transport and queueing only delay a
message, so the largest offset seen is the best estimate (the least-delayed message). It decays by
``DRIFT_S_PER_S`` so that clock drift is followed. The age of a state is then ``now() - state.t``: a
message read late because it was queued or delayed is old even though it was read just now.

TIMESYNC measures the offset better (the transport latency included): the link sends a request
stamped with the local clock every ``TIMESYNC_PERIOD_S``; the autopilot answers with its own time, and
``offset = tc1 - (ts1 + now) / 2``: exact when the latency is the same both ways, and whatever the split,
the age of a message that just arrived is then half the round trip. A long round trip is used too:
when the link itself is slow, the data IS old, and a constant delay (which the arrivals cannot see:
every message is late by the same amount) must show in the age. Of the last ``TIMESYNC_WINDOW``
answers the one with the shortest round trip is used (as NTP's clock filter does): one answer delayed
on its way (a peer that answered late, an answer read late because the companion itself was stalled)
does not move the estimate, while a latency that lasts is in every answer. The arrivals bound the
offset from below (a message cannot arrive before it was stamped), so the larger of the two is used.

This holds only while the autopilot's clock runs at the local clock's rate (a real autopilot). A
simulator that runs faster than real time, or waits in lockstep, does not: the rate of autopilot
time over local time is measured every ``RATE_WINDOW_S`` and, when it is not within
``REAL_TIME_TOL`` of 1, :meth:`age` reports 0 (the companion's own gaps are measured in autopilot
time and need no local clock). The rate is measured between the least-delayed message of each window
(the one with the largest offset) and that of a window at least half a window earlier, so a burst of
messages read late (a loaded companion) does not make a real autopilot look slow.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

DRIFT_S_PER_S = 0.01  # s/s: how fast the offset estimate may fall back
RATE_WINDOW_S = 1.0  # s of local time per rate measurement
REAL_TIME_TOL = 0.05  # |rate - 1| within this = autopilot time runs in real time
TIMESYNC_PERIOD_S = 1.0  # s of local time between TIMESYNC requests
TIMESYNC_WINDOW = 5  # answers; the one with the shortest round trip gives the offset


class AutopilotClock:
    def __init__(self, clock: Callable[[], float]):
        self.clock = clock
        self.reset()

    def reset(self) -> None:
        """No estimate (start, or the autopilot rebooted: its clock started again)."""
        self.offset: float | None = None  # autopilot - local (s), from arrivals
        self.sync_offset: float | None = None  # autopilot - local (s), from TIMESYNC
        self.sync_rtt: float | None = None  # s, its round trip
        self._syncs: deque[tuple[float, float]] = deque(maxlen=TIMESYNC_WINDOW)  # (rtt, offset)
        self.rate: float | None = None  # autopilot s per local s, over the last window
        self._at = 0.0
        self._window_at: float | None = None  # local time the current rate window started
        self._best: tuple[float, float, float] | None = None  # (offset, local, autopilot): the window's
        self._bests: deque[tuple[float, float, float]] = deque(maxlen=3)  # least-delayed, past windows

    def on_time(self, t_autopilot: float) -> None:
        """A message stamped ``t_autopilot`` (s) arrived now."""
        now = self.clock()
        sample = t_autopilot - now
        if self.offset is None:
            self.offset = sample
        else:
            self.offset = max(sample, self.offset - DRIFT_S_PER_S * max(now - self._at, 0.0))
        self._at = now
        if self._best is None or sample > self._best[0]:
            self._best = (sample, now, t_autopilot)
        if self._window_at is None:
            self._window_at = now
        elif now - self._window_at >= RATE_WINDOW_S:
            _, local, ap = self._best
            for _, local0, ap0 in self._bests:  # the longest baseline of at least half a window
                if local - local0 >= 0.5 * RATE_WINDOW_S:
                    self.rate = (ap - ap0) / (local - local0)
                    break
            self._bests.append(self._best)
            self._best, self._window_at = None, now

    def request_stamp(self) -> int:
        """ts1 (ns) of a TIMESYNC request: the local clock, never a whole millisecond (a lockstep tick is)."""
        ns = int(self.clock() * 1e9)
        return ns + 1 if ns % 1_000_000 == 0 else ns

    def on_timesync(self, tc1_ns: int, ts1_ns: int) -> None:
        """The autopilot's answer (its time ``tc1``) to our request stamped ``ts1``."""
        now = self.clock()
        rtt = now - ts1_ns * 1e-9
        if rtt >= 0.0:
            self._syncs.append((rtt, tc1_ns * 1e-9 - (ts1_ns * 1e-9 + now) / 2.0))
            self.sync_rtt, self.sync_offset = min(self._syncs)

    @property
    def real_time(self) -> bool:
        return self.rate is not None and abs(self.rate - 1.0) <= REAL_TIME_TOL

    def now(self) -> float | None:
        """Autopilot time now (s), or None before the first stamped message or TIMESYNC answer."""
        known = [o for o in (self.sync_offset, self.offset) if o is not None]
        return self.clock() + max(known) if known else None

    def age(self, t_autopilot: float) -> float:
        """How old a state stamped ``t_autopilot`` is now (s); 0 when it cannot be measured (no estimate
        yet, or autopilot time not running in real time)."""
        now = self.now()
        if now is None or not self.real_time:
            return 0.0
        return max(now - t_autopilot, 0.0)


__all__ = ["AutopilotClock"]

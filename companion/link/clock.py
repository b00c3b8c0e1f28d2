"""Autopilot time now, from the local clock: how old a message is when the companion acts on it.

The autopilot's clock need not run at the local clock's rate: a simulator runs at 0.5-10x real time
(and slower than asked when its machine is loaded: PX4 SIH at 0.94-0.97x), a real autopilot's crystal
drifts by tens of ppm. So the estimate is a line, autopilot time = a + rate * local time, and every age
is measured in autopilot seconds.

Every message stamped with ``time_boot_ms`` is a sample (local arrival, stamp). Transport and queueing
only delay a message, so each sample lies on or below the line, the least-delayed ones on it:

* the rate: the arrivals are binned by ``BIN_S`` of local time, each bin keeping its least-delayed
  sample; the rate is the slope of the upper convex hull of the bins of the last ``RATE_WINDOW_S``, on
  its edge above the window's middle (the line above every sample that is closest to them: the
  least-delayed samples define it, a burst read late lies below it and does not count). It is known
  once the bins span ``RATE_MIN_S``;
* autopilot time now: the newest estimate advances by ``rate * (1 - RATE_MARGIN)`` per local second and
  every arrival lifts it to its stamp if that is later (each stamp is a lower bound: a message cannot
  arrive before it was stamped). Advanced a little slower than the rate, it is a lower bound too while
  the rate does not fall by more than the margin faster than the fit follows it, so an age from it is
  never larger than the true age (no false stale); a delay shows as it happens (a report read 0.3 s late
  is ``0.3 * rate`` old, less the margin). While the rate is not yet known the estimate advances
  by 0: it is the newest stamp seen, which makes nothing look stale and still shows every delay that is
  measurable in autopilot time (a state older than the newest one read).

The arrivals cannot see a delay that every message has (a slow link): TIMESYNC measures it. The link
sends a request stamped with the local clock every ``TIMESYNC_PERIOD_S``; the autopilot answers with
its own time; the round trip, half of it each way, is the transit every message has, so autopilot
time now is the arrivals' estimate plus ``rate * rtt / 2`` (whatever the split of the delay, the age of
a message that just arrived is then half the round trip). Of the last ``TIMESYNC_WINDOW`` answers the
one with the shortest round trip is used (as NTP's clock filter does): one answer delayed on its way
(a peer that answered late, an answer read late because the companion itself was stalled) does not
move the estimate, while a latency that lasts is in every answer. The answer's own stamp is an
arrival too (a lower bound like any other). A delay that starts in flight shows in the arrivals at once
and, once it is in every answer of the window, in the round trip (before the rate fit, about half a
window later, starts to take part of it for a slower clock).

What no clock can see, in either source: a delay that grows steadily for longer than the rate window
looks like a slower autopilot. Such a delay is caught while it grows past the stale bound (the fit
follows a new slope only after about half a window), and a companion's own stall is measured in
autopilot time without any clock (the gap between the stamps it answered,
:mod:`companion.safety.freshness`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

BIN_S = 0.25  # s of local time per bin of arrivals (its least-delayed sample is kept)
RATE_WINDOW_S = 12.0  # s of local time of bins the rate is fitted over
RATE_MIN_S = 1.0  # s the bins must span before the rate is known
RATE_MARGIN = 0.01  # autopilot time now advances this fraction slower than the rate (a lower bound)
TIMESYNC_PERIOD_S = 1.0  # s of local time between TIMESYNC requests
TIMESYNC_WINDOW = 5  # answers; the one with the shortest round trip gives the latency


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


class AutopilotClock:
    def __init__(self, clock: Callable[[], float]):
        self.clock = clock
        self.reset()

    def reset(self) -> None:
        """No estimate (start, or the autopilot rebooted: its clock started again)."""
        self.rate: float | None = None  # autopilot s per local s
        self.sync_rtt: float | None = None  # s, the shortest round trip of the last answers
        self.sync_offset: float | None = None  # autopilot - local (s) at that round trip's midpoint
        self._syncs: deque[tuple[float, float]] = deque(maxlen=TIMESYNC_WINDOW)  # (rtt, offset)
        self._ap: float | None = None  # autopilot time (s) at local time _at: the arrivals' lower bound
        self._at = 0.0
        self._bins: deque[tuple[float, float]] = deque()  # (local, autopilot), each bin's least delayed
        self._bin: tuple[float, float] | None = None  # the open bin's, which ends at _bin_end
        self._bin_end = 0.0

    @property
    def _advance(self) -> float:
        """Autopilot s per local s the estimate advances by between arrivals."""
        return 0.0 if self.rate is None else max(self.rate * (1.0 - RATE_MARGIN), 0.0)

    def _arrival(self, now: float, t_autopilot: float) -> None:
        if self._ap is None:
            self._ap = t_autopilot
        else:
            self._ap = max(t_autopilot, self._ap + self._advance * max(now - self._at, 0.0))
        self._at = now
        ref = 1.0 if self.rate is None else self.rate
        if self._bin is None or now >= self._bin_end:
            if self._bin is not None:
                self._bins.append(self._bin)
                while self._bins and self._bins[0][0] < now - RATE_WINDOW_S:
                    self._bins.popleft()
                self._fit()
            self._bin, self._bin_end = (now, t_autopilot), now + BIN_S
        elif t_autopilot - ref * now > self._bin[1] - ref * self._bin[0]:
            self._bin = (now, t_autopilot)

    def _fit(self) -> None:
        """The rate: the slope of the bins' upper hull above the window's middle."""
        pts = self._bins
        if len(pts) < 2 or pts[-1][0] - pts[0][0] < RATE_MIN_S:
            return
        hull: list[tuple[float, float]] = []
        for p in pts:
            while len(hull) >= 2 and _cross(hull[-2], hull[-1], p) >= 0.0:
                hull.pop()
            hull.append(p)
        middle = 0.5 * (pts[0][0] + pts[-1][0])
        k = next(i for i in range(1, len(hull)) if hull[i][0] >= middle or i == len(hull) - 1)
        (l0, t0), (l1, t1) = hull[k - 1], hull[k]
        self.rate = (t1 - t0) / (l1 - l0)

    def on_time(self, t_autopilot: float) -> None:
        """A message stamped ``t_autopilot`` (s) arrived now."""
        self._arrival(self.clock(), t_autopilot)

    def request_stamp(self) -> int:
        """ts1 (ns) of a TIMESYNC request: the local clock, never a whole millisecond (a lockstep tick is)."""
        ns = int(self.clock() * 1e9)
        return ns + 1 if ns % 1_000_000 == 0 else ns

    def on_timesync(self, tc1_ns: int, ts1_ns: int) -> None:
        """The autopilot's answer (its time ``tc1``) to our request stamped ``ts1``."""
        now = self.clock()
        rtt, tc1 = now - ts1_ns * 1e-9, tc1_ns * 1e-9
        if rtt < 0.0:
            return
        self._arrival(now, tc1)
        self._syncs.append((rtt, tc1 - (ts1_ns * 1e-9 + now) / 2.0))
        self.sync_rtt, self.sync_offset = min(self._syncs)

    def now(self) -> float | None:
        """Autopilot time now (s), or None before the first stamped message or TIMESYNC answer."""
        if self._ap is None:
            return None
        latency = 0.0 if self.sync_rtt is None else self.sync_rtt / 2.0
        return self._ap + self._advance * (max(self.clock() - self._at, 0.0) + latency)

    def age(self, t_autopilot: float) -> float:
        """How old a state stamped ``t_autopilot`` is now, in autopilot seconds (0 before any estimate)."""
        now = self.now()
        return 0.0 if now is None else max(now - t_autopilot, 0.0)


__all__ = ["AutopilotClock"]

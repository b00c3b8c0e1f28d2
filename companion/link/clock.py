"""Autopilot time now, from the local clock: how old a message is when the companion acts on it.

The autopilot's clock need not run at the local clock's rate, nor at a steady one: a simulator runs at
0.5-10x real time and slower than asked, unevenly, when its machine is loaded (PX4 SIH at 0.94-0.97x;
ArduCopter at ``--speedup 5`` measured at 1.6-2.7x from one second to the next), and a real autopilot's
crystal drifts by tens of ppm. So every age is in autopilot seconds, and the estimate of autopilot time
reaches back only to the newest message read:

* autopilot time now = the newest stamp read (``time_boot_ms``; a TIMESYNC answer's ``tc1`` counts
  too) + ``rate * (1 - RATE_MARGIN)`` times the local time since it was read + the transit TIMESYNC
  measures (below). Nothing arrives before it was stamped, so without the transit term this is a lower
  bound of the autopilot's time whatever its rate did before the newest message: an ordinary message
  never looks old. A state older than the newest one read (answered after newer reports queued behind
  it) is old by the difference of their stamps; a state read and then left unanswered (a slow cycle) by
  ``rate`` times the wait.
* the rate (autopilot s per local s) only converts local delays into autopilot seconds: the arrivals are
  binned by ``BIN_S`` of local time, each bin keeping its least-delayed sample; the rate is the slope of
  the upper convex hull of the bins of the last ``RATE_WINDOW_S``, on its edge above the window's middle
  (the least-delayed samples define it; a burst read late lies below it). Until the bins span
  ``RATE_MIN_S`` it is not known and counts as 0: the age is then the difference of stamps alone.

The arrivals cannot see a delay that every message has (a slow link): TIMESYNC measures it. The link
sends a request stamped with the local clock every ``TIMESYNC_PERIOD_S``; the autopilot answers with
its own time; the round trip, half of it each way, is the transit every message has, so ``rate * rtt /
2`` is added (whatever the split of the delay, the age of a message that just arrived is then half the
round trip). Of the last ``TIMESYNC_WINDOW`` answers the one with the shortest round trip is used (as
NTP's clock filter does): one answer delayed on its way (a peer that answered late, an answer read late
because the companion itself was stalled) does not move the estimate, while a latency that lasts is in
every answer -- so a link that becomes slow in flight is seen once its slow answers fill the window,
within ``TIMESYNC_WINDOW + 1`` s.

What the age does not show, the gap does (:mod:`companion.safety.freshness`): a companion that stalled
and then drained the reports queued meanwhile answers the newest one, whose stamp is ahead of the last
one answered by the stall, in autopilot time, at any rate.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

BIN_S = 0.25  # s of local time per bin of arrivals (its least-delayed sample is kept)
RATE_WINDOW_S = 12.0  # s of local time of bins the rate is fitted over
RATE_MIN_S = 1.0  # s the bins must span before the rate is known
RATE_MARGIN = 0.01  # local delays count this fraction slower than the rate (a lower bound)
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
        self._newest: float | None = None  # the newest stamp read (s), at local time _at
        self._at = 0.0
        self._bins: deque[tuple[float, float]] = deque()  # (local, autopilot), each bin's least delayed
        self._bin: tuple[float, float] | None = None  # the open bin's, which ends at _bin_end
        self._bin_end = 0.0

    @property
    def _advance(self) -> float:
        """Autopilot s per local s the estimate advances by between arrivals."""
        return 0.0 if self.rate is None else max(self.rate * (1.0 - RATE_MARGIN), 0.0)

    def _arrival(self, now: float, t_autopilot: float) -> None:
        if self._newest is None or t_autopilot >= self._newest:
            self._newest, self._at = t_autopilot, now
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
        if self._newest is None:
            return None
        latency = 0.0 if self.sync_rtt is None else self.sync_rtt / 2.0
        return self._newest + self._advance * (max(self.clock() - self._at, 0.0) + latency)

    def age(self, t_autopilot: float) -> float:
        """How old a state stamped ``t_autopilot`` is now, in autopilot seconds (0 before any estimate)."""
        now = self.now()
        return 0.0 if now is None else max(now - t_autopilot, 0.0)


__all__ = ["AutopilotClock"]

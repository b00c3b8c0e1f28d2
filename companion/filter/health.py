"""Rangefinder health as the autopilots judge it, and a stuck-sensor detector."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SensorHealth:
    """Snapshot of the rangefinder's health (what safety and the log see)."""

    healthy: bool
    stuck: bool = False
    glitching: bool = False  # a glitch is being held right now
    last_good_t: float | None = None  # s, autopilot time of the newest good reading
    state: str = "init"  # "init" | "healthy" | "unhealthy" | "stuck"
    reason: str = "no reading yet"


class HealthMonitor:
    """Healthy after ``healthy_after`` good readings in a row; unhealthy after ``timeout_s`` without one.

    ArduPilot's rangefinder is "good" only after a few valid readings in a row and goes to
    NoData after 500 ms of silence; PX4 similarly times out. A bad reading (no return, gated)
    only breaks the streak; once healthy, only the timeout makes the sensor unhealthy, so an
    occasional spike does not make health flap. Transitions are appended to ``events``.
    """

    def __init__(self, healthy_after: int = 3, timeout_s: float = 1.0):
        if healthy_after < 1 or timeout_s <= 0:
            raise ValueError("HealthMonitor: healthy_after must be >= 1 and timeout_s > 0")
        self.healthy_after = healthy_after
        self.timeout_s = timeout_s
        self.events: list[tuple[float, str]] = []
        self.reset()

    def reset(self) -> None:
        self.state = "init"
        self.reason = "no reading yet"
        self.streak = 0
        self.last_good_t: float | None = None
        self._t_start: float | None = None

    @property
    def healthy(self) -> bool:
        return self.state == "healthy"

    def _go(self, t: float, state: str, reason: str) -> None:
        if state != self.state:
            self.events.append((t, f"rangefinder {self.state} -> {state}: {reason}"))
        self.state, self.reason = state, reason

    def good(self, t: float) -> None:
        self._seen(t)
        self.streak += 1
        self.last_good_t = t
        if self.state != "healthy" and self.streak >= self.healthy_after:
            self._go(t, "healthy", f"{self.streak} good readings in a row")

    def bad(self, t: float, reason: str) -> None:
        """A reading that is not good (no return, gated, invalid): breaks the streak."""
        self._seen(t)
        self.streak = 0
        if self.state != "healthy":
            self.reason = reason
        self.tick(t)

    def tick(self, t: float) -> None:
        self._seen(t)
        ref = self.last_good_t if self.last_good_t is not None else self._t_start
        if self.state in ("init", "healthy") and t - ref > self.timeout_s:
            what = "no good reading since start" if self.last_good_t is None else "no good reading"
            self._go(t, "unhealthy", f"{what} for {t - ref:.2f} s (timeout {self.timeout_s:.2f} s)")
            self.streak = 0

    def _seen(self, t: float) -> None:
        if self._t_start is None:
            self._t_start = t


class StuckDetector:
    """Flags a range varying by less than ``tol_m`` over ``stuck_s`` while moving faster than ``min_speed``.

    Over real terrain a moving vehicle always sees its range change by more than a few cm; a
    frozen value means a frozen sensor or driver. Caveat: a noise-free synthetic sensor over
    perfectly flat ground (or a perfectly tracked uniform slope) looks stuck too; set
    ``stuck_s <= 0`` to disable. Any slower-than-``min_speed`` sample restarts the window.
    """

    def __init__(self, stuck_s: float = 3.0, tol_m: float = 0.02, min_speed: float = 1.0):
        self.stuck_s = stuck_s
        self.tol_m = tol_m
        self.min_speed = min_speed
        self._buf: deque[tuple[float, float]] = deque()
        # monotonic queues of (sample number, range) over the window: its max and min in O(1)
        self._hi: deque[tuple[int, float]] = deque()
        self._lo: deque[tuple[int, float]] = deque()
        self._seq = 0  # number of the next sample
        self._first = 0  # number of the oldest sample in the window
        self.stuck = False

    def reset(self) -> None:
        self._buf.clear()
        self._hi.clear()
        self._lo.clear()
        self._first = self._seq
        self.stuck = False

    def update(self, t: float, distance_m: float, speed_mps: float) -> bool:
        if self.stuck_s <= 0:
            return False
        if speed_mps <= self.min_speed:
            self.reset()
            return False
        buf, hi, lo = self._buf, self._hi, self._lo
        seq = self._seq
        self._seq = seq + 1
        buf.append((t, distance_m))
        while hi and hi[-1][1] <= distance_m:
            hi.pop()
        hi.append((seq, distance_m))
        while lo and lo[-1][1] >= distance_m:
            lo.pop()
        lo.append((seq, distance_m))
        while len(buf) > 1 and t - buf[1][0] >= self.stuck_s:
            buf.popleft()
            self._first += 1
        first = self._first
        while hi[0][0] < first:
            hi.popleft()
        while lo[0][0] < first:
            lo.popleft()
        span_t = t - buf[0][0]
        self.stuck = span_t >= self.stuck_s and hi[0][1] - lo[0][1] <= self.tol_m
        return self.stuck

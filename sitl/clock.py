"""Simulated time and its pacing against the wall clock.

``VirtualClock`` is the one time base of the emulator: every ``time_boot_ms``/``time_usec`` and every
autopilot-side timeout (GUID_TIMEOUT, offboard loss) reads it. ``Pacer`` is the only thing that looks at
the wall clock: it sleeps so simulated time runs at ``speedup`` x wall time (0 = as fast as possible).
"""

from __future__ import annotations

import time


class VirtualClock:
    """Simulated seconds since boot, advanced in whole physics steps (no float drift: counts steps)."""

    def __init__(self, dt: float):
        self.dt = dt
        self.steps = 0

    @property
    def t(self) -> float:
        return self.steps * self.dt

    def advance(self, n: int = 1) -> float:
        self.steps += n
        return self.steps * self.dt


class Pacer:
    """Hold simulated time at ``speedup`` x wall time; ``speedup <= 0`` means no pacing."""

    def __init__(self, speedup: float, wall=time.monotonic, sleep=time.sleep):
        self.speedup = speedup
        self._wall, self._sleep = wall, sleep
        self._wall0: float | None = None
        self._sim0 = 0.0

    def reset(self, sim_t: float) -> None:
        self._wall0, self._sim0 = self._wall(), sim_t

    def wait_until(self, sim_t: float) -> float:
        """Sleep until the wall clock reaches the moment for ``sim_t``; returns the seconds slept."""
        if self.speedup <= 0:
            return 0.0
        if self._wall0 is None:
            self.reset(sim_t)
            return 0.0
        due = self._wall0 + (sim_t - self._sim0) / self.speedup
        lag = due - self._wall()
        if lag > 0:
            self._sleep(lag)
            return lag
        if lag < -1.0:  # far behind (a stall, a debugger): re-anchor instead of racing to catch up
            self.reset(sim_t)
        return 0.0

"""Never act on stale data: the age of the newest state and the gap between control cycles.

An attitude target is flown by the autopilot until the next one arrives (or its own timeout), so the
companion must know how old the state it answers is, and how long the autopilot has flown its last
answer. Both are measured in autopilot time:

* the age of the newest state: the autopilot's time now (estimated, :mod:`companion.link.clock`)
  minus the state's stamp -- data queued or delayed on the way;
* the gap: the newest state's stamp minus that of the state answered last -- the companion itself
  stalled (a garbage-collection pause, a blocked write, CPU starvation) while the autopilot flew on.

Either one above ``stale_s`` is stale. The companion then stops commanding attitude and asks the
autopilot to hold; it re-engages by itself only after ``reengage_s`` of fresh data.
"""

from __future__ import annotations


class Freshness:
    def __init__(self, stale_s: float = 0.1, reengage_s: float = 0.5):
        self.stale_s = stale_s
        self.reengage_s = reengage_s
        self.reset()

    def reset(self) -> None:
        self._last_t: float | None = None
        self._fresh_since: float | None = None
        self.age_s = 0.0
        self.gap_s = 0.0

    def check(self, t: float, age_s: float) -> str | None:
        """The state stamped ``t`` (s) is answered now, ``age_s`` old: why it is stale, or None."""
        self.gap_s = 0.0 if self._last_t is None else t - self._last_t
        self.age_s = age_s
        self._last_t = t
        why = None
        if age_s > self.stale_s:
            why = f"newest state {age_s:.2f} s old (> {self.stale_s:g} s)"
        elif self.gap_s > self.stale_s:
            why = f"no control cycle for {self.gap_s:.2f} s (> {self.stale_s:g} s)"
        if why is not None:
            self._fresh_since = None
        elif self._fresh_since is None:
            self._fresh_since = t
        return why

    @property
    def last_t(self) -> float | None:
        """The stamp (s) of the state answered last."""
        return self._last_t

    def fresh_for(self, t: float) -> float:
        """How long (s) the data has been fresh without a break at time ``t``."""
        return 0.0 if self._fresh_since is None else t - self._fresh_since

    def may_reengage(self, t: float) -> bool:
        return self._fresh_since is not None and self.fresh_for(t) >= self.reengage_s


__all__ = ["Freshness"]

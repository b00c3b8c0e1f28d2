"""Live and replay: the two ways the companion runs, as two policies instead of flags.

Live talks to an autopilot: it requests streams, checks parameters, may take off by itself, streams
PX4's pre-OFFBOARD setpoints, says what it does in STATUSTEXT and (lockstep) answers every report.
Replay has a sink for a link: it engages where the recording did (inbound message indices from the
log's /state) or, without them (a .tlog), when the recorded vehicle is in GUIDED/OFFBOARD in the air,
and it takes the recorded autopilot's answers as they come.
"""

from __future__ import annotations

import enum


class Engagement(enum.Enum):
    DECIDE = "decide"  # the mission decides (the pilot's mode)
    WAIT = "wait"  # not yet: the recording engaged later
    NOW = "now"  # the recording engaged here


class LivePolicy:
    name = "live"
    talks_to_autopilot = True  # stream requests, parameter checks, STATUSTEXT, PX4 pre-streaming
    record_setpoints = False
    pilot_may_engage = True

    def lockstep_ticks(self, lockstep: bool) -> bool:
        return lockstep

    def may_take_off(self, auto_takeoff: bool) -> bool:
        return auto_takeoff

    def recorded_engagement(self, n_in: int, have_position: bool) -> Engagement:
        return Engagement.DECIDE

    def hold_confirmed(self, op) -> bool:
        """Whether the autopilot's answer to the hold request counts as holding."""
        return op.ok

    def recorded_calibrations(self, n_in: int) -> list[dict]:
        """Recorded /calibration rows due at inbound message count ``n_in`` (live: none, it calibrates)."""
        return []


class ReplayPolicy(LivePolicy):
    name = "replay"
    talks_to_autopilot = False
    record_setpoints = True

    def __init__(self, engage_at: list[int] | None = None, calibrations: list[dict] | None = None):
        """``engage_at``: inbound message indices (1-based) where the recording engaged; None (a .tlog)
        = engage when the recorded vehicle was in the offboard mode, armed, in the air. ``calibrations``:
        the log's /calibration rows (each applied from its ``n_from``)."""
        self.pilot_may_engage = engage_at is None
        self._engage_at = sorted(engage_at or [])
        self._calibrations = sorted(calibrations or [], key=lambda r: int(r.get("n_from") or 0))

    def recorded_calibrations(self, n_in: int) -> list[dict]:
        due = [r for r in self._calibrations if int(r.get("n_from") or 0) <= n_in]
        self._calibrations = self._calibrations[len(due) :]
        return due

    def lockstep_ticks(self, lockstep: bool) -> bool:
        return False

    def may_take_off(self, auto_takeoff: bool) -> bool:
        return False

    def recorded_engagement(self, n_in: int, have_position: bool) -> Engagement:
        if not self._engage_at:
            return Engagement.DECIDE
        if n_in >= self._engage_at[0] and have_position:
            while self._engage_at and self._engage_at[0] <= n_in:
                self._engage_at.pop(0)
            return Engagement.NOW
        return Engagement.WAIT

    def hold_confirmed(self, op) -> bool:
        return True  # the recorded autopilot did what it did


__all__ = ["Engagement", "LivePolicy", "ReplayPolicy"]

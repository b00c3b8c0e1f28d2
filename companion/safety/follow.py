"""Does the vehicle follow the attitude it is sent? (attitude mode's health check of the autopilot itself)

In attitude mode the companion flies the vehicle through SET_ATTITUDE_TARGET and trusts that the autopilot
turns it into that attitude. Nothing else in the loop notices when it does not: after a watchdog reset the
emulated ArduPilot held +5.3 deg for 34 s while -11.5 deg was sent, and the vehicle flew backwards to
-24 m/s, 254 m, the companion's controller asking for the tilt limit all along.

The check compares the attitude sent with the attitude reported (ATTITUDE's pitch and roll) through the
response the autopilot is expected to give: a first-order lag of ``tau_s`` (the attitude loop's time
constant: ArduCopter's ATC_ANG_PIT_P 4.5 1/s and PX4's MC_PITCH_P 6.5 1/s on their fast rate loops, the
thesis law's 5 1/s: about 0.2 s) on the target as the autopilot takes it:

* clipped to the autopilot's tilt limit (a target beyond it is flown at the limit: not a fault),
* seen from the vehicle's present heading (both autopilots turn the thrust vector first and the heading
  after: while the vehicle still turns toward the target's yaw, the tilt it flies is the target's thrust
  direction turned by the heading error).

A cycle is *not followed* when

* the error between that expected attitude and the reported one is beyond ``tol_rad + tau_s x |rate of
  the expected attitude|`` (a time-constant error of the model grows with how fast the target moves), and
* the target asks for all the tilt there is (at least ``SATURATED_FRACTION`` of the tighter of the
  companion's command limit and the autopilot's tilt limit) and the vehicle is short of it, in the
  target's direction, by more than that tolerance: the controller has no authority left to make up for
  the vehicle. An offset the controller flies around (a slow airframe's attitude law keeping the trim
  pitch of an airborne start: the emulated hexa_spray flies -9 deg against ~0 sent, at the speed asked)
  is not a fault; a vehicle that does not answer the targets at all drives the controller onto its limit
  within a second or two (the frozen attitude fault: 1.2 s on the thesis airframe).

A run of such cycles is judged after ``window_s``: the vehicle does not follow unless, on average since
the run began, the reported attitude has moved toward the expected one fast enough to close what is left
within ``CLOSING_WINDOWS`` windows (``moved / run >= e / (CLOSING_WINDOWS window_s)``: a vehicle slewing
at its torque limit toward a large step is following, only slower; a frozen one has not moved). Any
cycle within the tolerance ends the run. A gap in the attitude stream (a stall, a hold-here answer, the
hand-over) restarts the model from the reported attitude.

Pure: no I/O, no clock; the caller feeds each attitude cycle (:meth:`FollowCheck.cycle`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# a run in which the vehicle has moved toward the expected attitude fast enough to close what is left within
# this many windows is following, if slowly (a vehicle slewing at its torque limit toward a large step)
CLOSING_WINDOWS = 3.0
# a target tilted this fraction of the limit or more: the controller asks for all the authority it has
SATURATED_FRACTION = 0.9
GAP_TAUS = 2.0  # cycles further apart than this x tau: the model starts again from the reported attitude


@dataclass(frozen=True, slots=True)
class FollowVerdict:
    """The vehicle did not follow: the numbers the one event line names."""

    t: float  # s, when the verdict came
    since_t: float  # s, the first not-followed cycle of the run
    sent_pitch: float  # rad, the newest target as the autopilot takes it (clipped)
    sent_roll: float
    expected_pitch: float  # rad, through the lag (in the target's frame)
    expected_roll: float
    pitch: float  # rad, reported
    roll: float
    error: float  # rad, |expected - reported|
    tol: float  # rad, the tolerance of the newest cycle

    def text(self) -> str:
        d = math.degrees
        return (
            f"attitude not followed for {self.t - self.since_t:.1f} s: sent pitch {d(self.sent_pitch):.1f} "
            f"roll {d(self.sent_roll):.1f} deg, reported pitch {d(self.pitch):.1f} "
            f"roll {d(self.roll):.1f} deg "
            f"(error {d(self.error):.1f} deg > {d(self.tol):.1f} deg)"
        )


class FollowCheck:
    def __init__(
        self,
        tau_s: float,
        tol_rad: float,
        window_s: float,
        command_limit_rad: float,
        tilt_limit_rad: float | None = None,
    ):
        """``command_limit_rad``: the tilt the companion's controller commands at most (the model's pitch
        limit); ``tilt_limit_rad``: the autopilot's (None: unknown, targets taken as sent)."""
        if not (tau_s > 0 and tol_rad > 0 and window_s > 0):
            raise ValueError(
                f"FollowCheck: tau_s, tol_rad and window_s must be > 0 ({tau_s}, {tol_rad}, {window_s})"
            )
        self.tau_s, self.tol_rad, self.window_s = tau_s, tol_rad, window_s
        self.tilt_limit_rad = tilt_limit_rad
        lim = command_limit_rad if tilt_limit_rad is None else min(command_limit_rad, tilt_limit_rad)
        self.saturated_rad = SATURATED_FRACTION * lim  # a target this tilted asks for all there is
        self.verdict: FollowVerdict | None = None
        self.worst_s = 0.0  # s, the longest not-followed run so far (for the log / tests)
        self.worst_error = 0.0  # rad, the largest error of a not-followed cycle so far
        self.max_error = 0.0  # rad, the largest error of any cycle (followed or not)
        self.reset()

    def reset(self) -> None:
        """Start again (an engagement, a gap in the attitude stream): the model from the next report."""
        self._exp: tuple[float, float] | None = None  # (pitch, roll) rad expected
        self._sent: tuple[float, float] | None = None  # the newest target, clipped
        self._t: float | None = None  # s of the last cycle
        self._from = (0.0, 0.0)  # rad, the reported attitude (target frame) the run began at
        self._last = (0.0, 0.0)  # rad, the reported attitude (target frame) of the last cycle
        self._since: float | None = None

    def _clip(self, pitch: float, roll: float) -> tuple[float, float]:
        lim = self.tilt_limit_rad
        if lim is None:
            return pitch, roll
        return max(-lim, min(lim, pitch)), max(-lim, min(lim, roll))

    def cycle(
        self, t: float, pitch: float, roll: float, yaw: float, sent: tuple[float, float]
    ) -> FollowVerdict | None:
        """One attitude cycle at ``t``: the reported ``pitch``, ``roll`` (rad), ``yaw`` (rad, from the
        target's heading) and the target ``sent`` (pitch, roll rad) now, answering this report. The
        response to the target sent at the previous cycle is judged; returns the verdict once (then keeps
        it)."""
        if self.verdict is not None:
            return None
        prev_t, sent_prev = self._t, self._sent
        self._t, self._sent = t, self._clip(*sent)
        # the reported tilt in the target's frame: the thrust vector first, the heading after (while the
        # vehicle still turns toward the target's yaw, a pitch sent is flown partly as roll)
        c, s = math.cos(yaw), math.sin(yaw)
        rp, rr = c * pitch + s * roll, -s * pitch + c * roll
        last, self._last = self._last, (rp, rr)
        if prev_t is None or sent_prev is None or self._exp is None or t - prev_t > GAP_TAUS * self.tau_s:
            self._exp, self._since = (rp, rr), None
            return None
        dt = t - prev_t
        if dt <= 0.0:
            return None
        a = 1.0 - math.exp(-dt / self.tau_s)
        ep0, er0 = self._exp
        ep, er = ep0 + (sent_prev[0] - ep0) * a, er0 + (sent_prev[1] - er0) * a
        self._exp = (ep, er)
        err = math.hypot(rp - ep, rr - er)
        self.max_error = max(self.max_error, err)
        rate = math.hypot(ep - ep0, er - er0) / dt
        tol = self.tol_rad + self.tau_s * rate
        # the vehicle short of a target that asks for all the tilt there is, in the target's direction
        sp, sr = sent_prev
        n = math.hypot(sp, sr)
        short = n >= self.saturated_rad and ((ep - rp) * sp + (er - rr) * sr) / n > tol
        if err <= tol or not short:
            self._since = None
            return None
        if self._since is None:
            self._since, self._from = prev_t, last
        run = t - self._since
        # moving toward the expected attitude, on average since the run began, fast enough to close what is
        # left within CLOSING_WINDOWS windows: following, if slowly
        moved = ((rp - self._from[0]) * (ep - rp) + (rr - self._from[1]) * (er - rr)) / err
        closing = run > 0.0 and moved / run >= err / (CLOSING_WINDOWS * self.window_s)
        if not closing:
            self.worst_s = max(self.worst_s, run)
            self.worst_error = max(self.worst_error, err)
        if run < self.window_s or closing:
            return None
        self.verdict = FollowVerdict(t, self._since, *self._sent, ep, er, pitch, roll, err, tol)
        return self.verdict


__all__ = ["FollowCheck", "FollowVerdict"]

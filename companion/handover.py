"""Which hold the companion hands the vehicle to: one that holds without a pilot.

PX4's hold (AUTO.LOITER) holds position and altitude with no stick input. ArduCopter's LOITER does not:
it flies the pilot's throttle stick as a climb rate (``Copter::get_pilot_desired_climb_rate``,
ArduCopter/Attitude.cpp), so with an RC receiver whose throttle sits at minimum -- ArduCopter's own SITL
without a ground station's RC, or a transmitter left at idle -- LOITER descends at PILOT_SPEED_DN (0: at
PILOT_SPEED_UP) until it lands. Only a radio failsafe or an RC receiver never seen make that climb rate 0.
BRAKE (mode 17, ArduCopter/mode_brake.cpp) stops at the stopping point and holds altitude
(``set_pos_target_z_from_climb_rate`` 0): no stick is read, and its timeout to LOITER is only armed by
the Solo pause button (``timeout_to_loiter_ms``), never by DO_SET_MODE. So on ArduPilot the companion asks
for LOITER only when a pilot is there -- RC_CHANNELS heard recently, the throttle channel present and not
in the radio failsafe, and its stick inside LOITER's dead band (LOITER holds altitude) -- and for BRAKE
otherwise, saying why.

``Pilot`` is fed every message (RC_CHANNELS and the PARAM_VALUEs of the RC parameters it asks for);
``hold_mode`` is the choice. Pure: no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.link.encode import INTENT_MODES, Flavor

RC_FRESH_S = 3.0  # s of autopilot time: an RC_CHANNELS older than this says nothing about the pilot now
RC_STREAM_HZ = 1.0  # RC_CHANNELS asked for at this rate (ArduCopter streams nothing unasked)
# ArduCopter's defaults (Parameters.cpp, RC_Channel.cpp), used until the autopilot's own values are read
RC_DEFAULTS = {
    "RCMAP_THROTTLE": 3, "THR_DZ": 100, "PILOT_SPEED_UP": 250, "PILOT_SPEED_DN": 0, "FS_THR_ENABLE": 1,
    "FS_THR_VALUE": 975, "MIN": 1100, "MAX": 1900, "DZ": 30, "REVERSED": 0,
}  # fmt: skip
CHANNEL_KEYS = ("MIN", "MAX", "DZ", "REVERSED")  # RCn_<key> of the throttle channel n = RCMAP_THROTTLE


def throttle_control(pwm: int, p: dict) -> int:
    """``RC_Channel::pwm_to_range_dz``: the throttle channel's pwm (us) -> control_in 0..1000."""
    lo, hi, dz = int(p["MIN"]), int(p["MAX"]), int(p["DZ"])
    r = min(max(int(pwm), lo), hi)
    if int(p["REVERSED"]):
        r = hi - (r - lo)
    low = lo + dz
    return (1000 * (r - low)) // (hi - low) if r > low and hi > low else 0


def loiter_climb_mps(pwm: int | None, p: dict) -> float:
    """m/s ArduCopter's LOITER climbs at with the throttle channel at ``pwm`` us (None: no RC receiver ever
    seen; below FS_THR_VALUE with FS_THR_ENABLE: the radio failsafe): ``get_pilot_desired_climb_rate``
    around ``RC_Channel::get_control_mid`` with dead band THR_DZ, rates PILOT_SPEED_UP/DN (cm/s)."""
    if pwm is None or (int(p["FS_THR_ENABLE"]) and pwm < p["FS_THR_VALUE"]):
        return 0.0
    lo, hi, dz = int(p["MIN"]), int(p["MAX"]), int(p["DZ"])
    mid = (1000 * ((lo + hi) // 2 - (lo + dz))) // (hi - lo - dz) if hi - lo - dz > 0 else 500
    band = min(max(int(p["THR_DZ"]), 0), 400)
    top, bottom = mid + band, mid - band
    c = min(max(throttle_control(pwm, p), 0), 1000)
    up = abs(float(p["PILOT_SPEED_UP"]))
    dn = abs(float(p["PILOT_SPEED_DN"])) or up
    if c < bottom:
        return dn * (c - bottom) / bottom / 100.0
    if c > top:
        return up * (c - top) / (1000.0 - top) / 100.0
    return 0.0


@dataclass(frozen=True, slots=True)
class Hold:
    mode: str
    why: str  # why this hold ("" on PX4: its hold needs no pilot)


class Pilot:
    """What the autopilot says of the pilot: its RC_CHANNELS and the RC parameters (ArduPilot)."""

    def __init__(self) -> None:
        self.params: dict[str, float] = {}  # read so far, by parameter name
        self.rc = None  # the last RC_CHANNELS
        self.rc_t: float | None = None  # its autopilot time (s)
        self._asked: set[str] = set()
        self._key: tuple | None = None
        self._hold = Hold("", "")
        self._names_of: tuple[int, tuple[str, ...]] | None = None  # (throttle channel, its _names())

    def on_message(self, msg, t: float | None) -> None:
        kind = msg.get_type()
        if kind == "RC_CHANNELS":
            self.rc, self.rc_t = msg, t
        elif kind == "PARAM_VALUE":
            pid = msg.param_id.decode("ascii", "replace") if isinstance(msg.param_id, bytes) else msg.param_id
            pid = pid.rstrip("\x00")
            if pid in self._names() and math.isfinite(msg.param_value):
                self.params[pid] = float(msg.param_value)

    def _channel(self) -> int:
        return int(self.params.get("RCMAP_THROTTLE", RC_DEFAULTS["RCMAP_THROTTLE"]))

    def _names(self) -> tuple[str, ...]:
        """The RC parameters read, the throttle channel's by its number: built again only when that
        changes (``wanted`` asks on every message: building them was 6 of its 8 us, 0.09 s of an
        in-process flight's 2 s of companion CPU)."""
        n = self._channel()
        if self._names_of is None or self._names_of[0] != n:
            names = [k for k in RC_DEFAULTS if k not in CHANNEL_KEYS] + [f"RC{n}_{k}" for k in CHANNEL_KEYS]
            self._names_of = (n, tuple(names))
        return self._names_of[1]

    def wanted(self) -> list[str]:
        """Parameters to read (once each; the throttle channel's once RCMAP_THROTTLE is known)."""
        names = self._names() if "RCMAP_THROTTLE" in self.params else ("RCMAP_THROTTLE",)
        out = [n for n in names if n not in self._asked]
        self._asked.update(out)
        return out

    def rc_params(self) -> dict:
        n = self._channel()
        p = {k: self.params.get(k, v) for k, v in RC_DEFAULTS.items() if k not in CHANNEL_KEYS}
        p.update({k: self.params.get(f"RC{n}_{k}", RC_DEFAULTS[k]) for k in CHANNEL_KEYS})
        return p

    def throttle_pwm(self) -> int | None:
        """The throttle channel's pwm (us) in the last RC_CHANNELS; None: none, or no such channel."""
        rc, n = self.rc, self._channel()
        if rc is None or not 1 <= n <= 18 or rc.chancount < n:
            return None
        pwm = getattr(rc, f"chan{n}_raw")
        return None if pwm in (0, 0xFFFF) else int(pwm)

    def hold(self, flavor: Flavor | None, t: float | None) -> Hold:
        """The hold that holds: PX4 its AUTO.LOITER; ArduPilot LOITER with a pilot, else BRAKE (why).
        Asked on every message: decided again only when what it depends on changed."""
        stale = t is not None and self.rc_t is not None and t - self.rc_t > RC_FRESH_S
        key = (flavor, id(self.rc), len(self.params), stale)
        if key != self._key:
            self._key, self._hold = key, self._decide(flavor, t)
        return self._hold

    def _decide(self, flavor: Flavor | None, t: float | None) -> Hold:
        if flavor is not Flavor.ARDUPILOT:
            return Hold(INTENT_MODES[flavor or Flavor.GENERIC]["hold"], "")
        if self.rc is None:
            return Hold("BRAKE", "no RC_CHANNELS from the autopilot: no pilot known, LOITER could descend")
        if t is not None and self.rc_t is not None and t - self.rc_t > RC_FRESH_S:
            return Hold("BRAKE", f"no RC_CHANNELS for {t - self.rc_t:.1f} s: LOITER could descend")
        pwm, n, p = self.throttle_pwm(), self._channel(), self.rc_params()
        if pwm is None:
            return Hold("BRAKE", f"no RC input on the throttle channel {n}: no pilot")
        if int(p["FS_THR_ENABLE"]) and pwm < p["FS_THR_VALUE"]:
            return Hold("BRAKE", f"RC failsafe: throttle {pwm} us below FS_THR_VALUE {p['FS_THR_VALUE']:g}")
        climb = loiter_climb_mps(pwm, p)
        if climb < 0.0:
            return Hold(
                "BRAKE", f"RC throttle {pwm} us, below mid stick: LOITER would descend at {-climb:.1f} m/s"
            )
        if climb > 0.0:
            return Hold(
                "BRAKE", f"RC throttle {pwm} us, above mid stick: LOITER would climb at {climb:.1f} m/s"
            )
        return Hold("LOITER", f"RC throttle {pwm} us at mid stick: a pilot, LOITER holds")


__all__ = ["Hold", "Pilot", "RC_FRESH_S", "RC_STREAM_HZ", "loiter_climb_mps", "throttle_control"]

"""An autopilot that stops following the attitude it is sent, as a scheduled fault of the SITL.

``frozen@T[+D]`` (seconds of simulated time): from ``T`` for ``D`` seconds (no ``D``: to the end) the
autopilot takes every SET_ATTITUDE_TARGET as before -- acknowledged by its flow (no timeout, no
rejection), its thrust flown -- but keeps the pitch and roll of the target it was flying at ``T``: the
attitude is frozen. That is what the emulated ArduPilot did after a watchdog reset before its attitude
loop started from the rate it found (tests/test_reboot.py): the companion's targets had no effect on the
attitude, nothing on the link said so. Each start and end goes to the truth log's ``/faults``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

KINDS = ("frozen",)
_SPEC = re.compile(r"^(?P<kind>[a-z_]+)@(?P<at>[0-9.eE+-]+?)(?:\+(?P<dur>[0-9.eE+-]+))?$")


class AttitudeFaultError(ValueError):
    """An attitude fault specification that cannot be used; the message names it."""


@dataclass(frozen=True, slots=True)
class AttitudeFault:
    kind: str
    at_s: float  # s simulated time it starts
    dur_s: float = math.inf  # s it lasts

    def active(self, t: float) -> bool:
        return self.at_s - 1e-9 <= t < self.at_s + self.dur_s - 1e-9

    def spec(self) -> str:
        return f"{self.kind}@{self.at_s:g}" + ("" if math.isinf(self.dur_s) else f"+{self.dur_s:g}")


def parse_attitude_fault(text: str) -> AttitudeFault:
    """``"frozen@12"`` or ``"frozen@12+5"`` -> AttitudeFault; raises AttitudeFaultError naming ``text``."""
    m = _SPEC.match(text.strip())
    try:
        at = float(m.group("at")) if m else math.nan
        dur = math.inf if m is None or m.group("dur") is None else float(m.group("dur"))
    except ValueError:
        at = dur = math.nan
    if m is None or m.group("kind") not in KINDS or not (math.isfinite(at) and at >= 0 and dur > 0):
        raise AttitudeFaultError(
            f"attitude fault {text!r}: expected KIND@T[+D] with KIND one of {', '.join(KINDS)}, T >= 0 and "
            "D > 0 seconds, e.g. frozen@12 or frozen@12+5"
        )
    return AttitudeFault(m.group("kind"), at, dur)

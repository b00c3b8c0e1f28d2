"""An autopilot reboot mid-flight, as a scheduled fault of the SITL: ``T[+D]`` (seconds of simulated time).

At ``T`` the flight controller resets: for ``D`` seconds (default ``WATCHDOG_GAP_S``) it sends nothing,
reads nothing and drives no motor (no output signal: the ESCs stop, as the reports of in-flight watchdog
resets describe). Then it boots again: ``time_boot_ms`` counts from the reset (so the first message after
the gap is stamped about ``D``), the streams are the boot defaults (ArduCopter streams nothing until asked),
parameters are what was stored (a PARAM_SET is saved by both autopilots, so it survives), and the
state is the flavor's: ArduPilot, armed before the reset, comes back armed in the mode it was in (its
watchdog boot skips the sensor calibrations and restores the armed state from persistent data); PX4 comes
back disarmed in its boot mode. See docs/mavlink.md ("Autopilot reboot in flight").
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

# s, a watchdog reset's silence: ArduPilot's watchdog boot skips the gyro, baro and airspeed calibrations
# ("allowing for very fast boot", ArduPilot PR 11082); what remains is the bootloader and the drivers' init
WATCHDOG_GAP_S = 0.3
_SPEC = re.compile(r"^(?P<at>[0-9.eE+-]+?)(?:\+(?P<gap>[0-9.eE+-]+))?$")


class RebootSpecError(ValueError):
    """A reboot specification that cannot be used; the message names it."""


@dataclass(frozen=True, slots=True)
class Reboot:
    at_s: float  # s simulated time of the reset
    gap_s: float = WATCHDOG_GAP_S  # s without the autopilot

    def spec(self) -> str:
        return f"{self.at_s:g}+{self.gap_s:g}"


def parse_reboot(text: str) -> Reboot:
    """``"12"`` or ``"12+0.5"`` -> Reboot; raises RebootSpecError naming ``text``."""
    m = _SPEC.match(text.strip())
    try:
        at = float(m.group("at")) if m else math.nan
        gap = WATCHDOG_GAP_S if m is None or m.group("gap") is None else float(m.group("gap"))
    except ValueError:
        at = gap = math.nan
    if not (math.isfinite(at) and at > 0 and math.isfinite(gap) and gap > 0):
        raise RebootSpecError(
            f"autopilot reboot {text!r}: expected T[+D] with T > 0 and D > 0 seconds, e.g. 12 or 12+0.5"
        )
    return Reboot(at, gap)

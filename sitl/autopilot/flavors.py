"""The two flavors the emulator can be: an ArduPilot Copter (``ARDUPILOT``) or a PX4 multicopter (``PX4``).

A flavor is data (``sitl.autopilot.rules.Flavor``: identity, modes, parameters, limits) plus its behaviour
(``Flavor.rules``: ``ArduPilotRules`` in ``sitl.autopilot.ardupilot``, ``Px4Rules`` in
``sitl.autopilot.px4``). No MAVLink objects here; ``sitl.autopilot.codec`` does the encoding and
``sitl.autopilot.core`` the state machine that consults the rules.
"""

from __future__ import annotations

from sitl.autopilot.ardupilot import ARDUPILOT, ardupilot_climb_rate
from sitl.autopilot.px4 import PX4, px4_mode
from sitl.autopilot.rules import AxisTarget, Flavor, Mode, Param, Rules

FLAVORS = {"ardupilot": ARDUPILOT, "px4": PX4}


def interpret_position_target(
    flavor: Flavor, type_mask: int, x: float, vx: float, alt: float, vz_up: float, **more
) -> AxisTarget:
    """SET_POSITION_TARGET_LOCAL_NED as ``flavor`` reads it (ArduPilot: whole groups; PX4: per axis, with
    its input check); ``more``: ``y``, ``vy``, ``accel`` (see ``Rules.interpret_position_target``)."""
    return flavor.rules.interpret_position_target(type_mask, x, vx, alt, vz_up, **more)


__all__ = [
    "ARDUPILOT",
    "FLAVORS",
    "PX4",
    "AxisTarget",
    "Flavor",
    "Mode",
    "Param",
    "Rules",
    "ardupilot_climb_rate",
    "interpret_position_target",
    "px4_mode",
]

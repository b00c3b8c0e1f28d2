"""Autopilot emulation: an ArduPilot Copter (default) or PX4 multicopter at the MAVLink level.

``flavors`` (identities, modes, parameters, setpoint rules), ``core`` (the state machine: arming, modes,
take-off, failsafes), ``control`` (the thesis PID inner loops), ``streams`` (telemetry scheduling) and
``codec`` (the only MAVLink <-> SI conversion).
"""

from sitl.autopilot.codec import Codec
from sitl.autopilot.core import Autopilot, AutopilotConfig
from sitl.autopilot.flavors import ARDUPILOT, FLAVORS, PX4, Flavor

__all__ = ["ARDUPILOT", "FLAVORS", "PX4", "Autopilot", "AutopilotConfig", "Codec", "Flavor"]

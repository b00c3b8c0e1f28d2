"""Controllers: plan + state -> command. Importing this package registers them all."""

from companion.control import lqi, mpc, pid, position  # noqa: F401  (registration)
from companion.control.base import CONTROLLERS, Controller, VehicleParams

__all__ = ["CONTROLLERS", "Controller", "VehicleParams"]

"""``position``: hand the plan to the autopilot as a position/velocity target.

``Command(mode="position")`` with ``alt = plan.alt_ref``, ``climb = plan.climb_ref`` (feed-forward),
``vx = plan.speed_ref`` and ``x`` a carrot: integrated at ``speed_ref`` from the first state's
``x`` (autopilots that need a full position then fly forward at the commanded speed), kept within
``max_lead_m`` of the vehicle so that a vehicle held back (wind, a slow-down) is not dragged toward
a carrot far ahead, nor one that overshot pulled back.
"""

from __future__ import annotations

from companion.control.base import CONTROLLERS, VehicleParams
from companion.messages import Command, Plan, VehicleState


@CONTROLLERS.register("position", "position mode: altitude + climb + speed targets, the autopilot tracks")
class PositionController:
    """Position-mode output: the autopilot tracks alt/climb/vx and an along-track carrot."""

    name = "position"
    mode = "position"

    def __init__(
        self,
        vehicle: VehicleParams,
        dt: float = 0.01,
        thrust_limits: bool = True,
        max_lead_m: float = 5.0,
    ):
        if max_lead_m <= 0:
            raise ValueError(f"position: max_lead_m must be > 0, got {max_lead_m}")
        self.vehicle = vehicle
        self.dt = dt
        self.max_lead_m = max_lead_m
        self.reset()

    def reset(self) -> None:
        self._x: float | None = None
        self._t: float | None = None

    def update(self, t: float, state: VehicleState, plan: Plan) -> Command:
        if self._x is None or self._t is None:
            self._x = state.x
        else:
            self._x += plan.speed_ref * max(t - self._t, 0.0)
        self._t = t
        self._x = min(max(self._x, state.x - self.max_lead_m), state.x + self.max_lead_m)
        return Command(
            t=t,
            mode="position",
            alt=plan.alt_ref,
            climb=plan.climb_ref,
            vx=plan.speed_ref,
            x=self._x,
            controller=self.name,
        )

"""The controller contract: ``update(t, state, plan) -> Command``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from companion.messages import Command, Plan, VehicleState
from companion.registry import Registry


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """The airframe numbers the companion's controllers need (thesis B.2 by default)."""

    mass_kg: float = 1.0
    g: float = 9.8  # m/s^2
    thrust_min_n: float = 0.0
    thrust_max_n: float = 100.0
    iyy: float = 0.002  # kg m^2
    max_pitch_rad: float = 0.2  # B.5 clamps the pitch command to +-0.2 rad


class Controller(Protocol):
    name: str
    mode: str  # "attitude" | "position"

    def update(self, t: float, state: VehicleState, plan: Plan) -> Command: ...

    def reset(self) -> None: ...


CONTROLLERS: Registry[Controller] = Registry("controller")

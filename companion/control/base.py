"""The controller contract: ``update(t, state, plan) -> Command``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from companion.airframe import Airframe, load_airframe
from companion.messages import Command, Plan, VehicleState
from companion.registry import Registry


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """The vehicle model the companion's controllers, planner limits and thrust normalisation use: an airframe
    file's numbers (``from_airframe``), possibly calibrated against the autopilot
    (``companion.control.calibration``). There are no defaults: every number comes from a file."""

    airframe: str  # the airframe name or file it came from
    mass_kg: float  # kg
    g: float  # m/s^2
    thrust_min_n: float  # N at throttle 0
    thrust_max_n: float  # N at throttle 1: SET_ATTITUDE_TARGET thrust = thrust_n / thrust_max_n
    iyy: float  # kg m^2, pitch inertia
    max_pitch_rad: float  # rad, pitch command limit (the airframe's / autopilot's tilt limit)
    max_climb_mps: float  # m/s, comfort climb rate
    max_descent_mps: float  # m/s, comfort descent rate
    max_vert_accel_mps2: float  # m/s^2, comfort vertical acceleration
    max_accel_mps2: float  # m/s^2, comfort horizontal acceleration
    speed_kp: float = 9.0  # rad per m/s, the forward-speed loop (the airframe's; B.5's by default)
    speed_ki: float = 0.0  # rad per m
    speed_kd: float = 0.5  # rad s per m

    @classmethod
    def from_airframe(cls, af: Airframe, source: str | None = None) -> VehicleParams:
        return cls(
            airframe=source or af.name,
            mass_kg=af.mass_kg,
            g=af.g,
            thrust_min_n=af.thrust_min_n,
            thrust_max_n=af.thrust_max_n,
            iyy=af.iyy,
            max_pitch_rad=af.tilt_max_rad,
            max_climb_mps=af.max_climb_mps,
            max_descent_mps=af.max_descent_mps,
            max_vert_accel_mps2=af.max_vert_accel_mps2,
            max_accel_mps2=af.max_accel_mps2,
            speed_kp=af.speed_kp,
            speed_ki=af.speed_ki,
            speed_kd=af.speed_kd,
        )

    @classmethod
    def load(cls, name_or_path: str) -> VehicleParams:
        """The model of a bundled airframe (``thesis``, ``realistic``, ...) or an airframe ``.toml``."""
        return cls.from_airframe(load_airframe(name_or_path), name_or_path)

    @property
    def hover_thrust_n(self) -> float:
        return self.mass_kg * self.g


class Controller(Protocol):
    name: str
    mode: str  # "attitude" | "position"

    def update(self, t: float, state: VehicleState, plan: Plan) -> Command: ...

    def reset(self) -> None: ...


CONTROLLERS: Registry[Controller] = Registry("controller")

"""The vehicle's true state as the rest of the SITL sees it (world LOCAL_NED axes, altitude up)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


@dataclass(frozen=True)  # no slots: the plain frozen __init__ is ~30% faster, and it runs every step
class VehicleTruth:
    x: float  # m, north (along track)
    y: float  # m, east
    alt: float  # m, up (= -z NED)
    vx: float  # m/s, north
    vy: float  # m/s, east
    vz_up: float  # m/s, up
    roll: float  # rad, phi (right wing down positive)
    pitch: float  # rad, theta (nose up positive)
    yaw: float  # rad, psi (nose east of north positive)
    roll_rate: float  # rad/s, body rate p
    pitch_rate: float  # rad/s, body rate q
    yaw_rate: float  # rad/s, body rate r
    thrust_n: float  # N, total thrust actually applied (after clamping, mixer limits and motor lag)


_new = object.__new__


def planar_truth(
    x: float, alt: float, vx: float, vz_up: float, pitch: float, pitch_rate: float, thrust_n: float
) -> VehicleTruth:
    """``VehicleTruth`` of the planar model (y, roll, yaw and their rates 0.0): the same object the
    constructor builds, ~2.5x faster (it fills ``__dict__`` at once instead of one frozen ``__setattr__``
    per field); the SITL builds one every physics step."""
    o = _new(VehicleTruth)
    o.__dict__.update(
        {
            "x": x,
            "y": 0.0,
            "alt": alt,
            "vx": vx,
            "vy": 0.0,
            "vz_up": vz_up,
            "roll": 0.0,
            "pitch": pitch,
            "yaw": 0.0,
            "roll_rate": 0.0,
            "pitch_rate": pitch_rate,
            "yaw_rate": 0.0,
            "thrust_n": thrust_n,
        }
    )
    return o


class Model(Protocol):
    """One vehicle model: advanced by fixed RK4 steps with the commanded wrench."""

    @property
    def truth(self) -> VehicleTruth: ...

    def step(self, dt: float, thrust_n: float, tau_roll: float, tau_pitch: float, tau_yaw: float) -> None: ...

    def set_ground(self, alt: float) -> None: ...

    def trim(self, alt: float, vx: float) -> None: ...


def rk4(f, s: tuple, u: tuple, p, dt: float) -> tuple:
    """One classical Runge-Kutta step of ``s' = f(s, u, p)`` with the input held over the step."""
    k1 = f(s, u, p)
    h = 0.5 * dt
    k2 = f(tuple([a + h * b for a, b in zip(s, k1, strict=True)]), u, p)
    k3 = f(tuple([a + h * b for a, b in zip(s, k2, strict=True)]), u, p)
    k4 = f(tuple([a + dt * b for a, b in zip(s, k3, strict=True)]), u, p)
    w = dt / 6.0
    return tuple(
        [a + w * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=True)]
    )

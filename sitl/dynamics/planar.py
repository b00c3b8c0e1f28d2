"""Planar (x-up plane, pitch only) quadrotor: thesis Appendix B.3 ``QM`` with our pitch sign.

State ``(x, alt, theta, vx, vz_up, q, thrust_n, tau_pitch)``; the last two are the *applied* thrust and pitch
torque, which follow the clamped commands through a first-order motor lag when ``motor_tau_s > 0``
(otherwise they equal the commands). Input ``(thrust_cmd, tau_cmd, wind_x, wind_up)``.

    xddot      = -sin(theta) U/m - k/m (vx - wx)
    alt_ddot   =  cos(theta) U/m - g - k/m (vz_up - wup)
    theta_ddot =  tau/Iyy
"""

from __future__ import annotations

import math

from sitl.dynamics.preset import Preset
from sitl.dynamics.truth import VehicleTruth
from sitl.dynamics.wind import Wind, WindConfig


def planar_derivative(s: tuple, u: tuple, p: Preset) -> tuple:
    """Time derivative of the planar state ``s`` under input ``u`` (see module docstring); pure."""
    _, _, th, vx, vz, q, thrust, tau = s
    m = p.mass_kg
    a = thrust / m
    k = p.linear_drag_n_per_mps / m
    ax = -math.sin(th) * a - k * (vx - u[2])
    az = math.cos(th) * a - p.g - k * (vz - u[3])
    lag = p.motor_tau_s
    if lag > 0.0:
        return (vx, vz, q, ax, az, tau / p.iyy, (u[0] - thrust) / lag, (u[1] - tau) / lag)
    return (vx, vz, q, ax, az, tau / p.iyy, 0.0, 0.0)


class PlanarModel:
    """The default SITL vehicle: pure-Python floats so one RK4 step costs a few microseconds."""

    kind = "planar"

    def __init__(self, preset: Preset, x: float = 0.0, alt: float = 0.0, wind: WindConfig | None = None):
        self.preset = preset
        self._wind = Wind(wind) if wind is not None and wind.enabled else None
        self._s = (float(x), float(alt), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._truth: VehicleTruth | None = None

    @property
    def state(self) -> tuple:
        """``(x, alt, theta, vx, vz_up, q, thrust_n, tau_pitch)`` in m, rad, m/s, rad/s, N, N m."""
        return self._s

    @state.setter
    def state(self, s: tuple) -> None:
        if len(s) != 8:
            raise ValueError(f"planar state has 8 elements, got {len(s)}")
        self._s = tuple(float(v) for v in s)
        self._truth = None

    @property
    def truth(self) -> VehicleTruth:
        if self._truth is None:
            x, alt, th, vx, vz, q, thrust, _ = self._s
            self._truth = VehicleTruth(x, 0.0, alt, vx, 0.0, vz, 0.0, th, 0.0, 0.0, q, 0.0, thrust)
        return self._truth

    def step(
        self, dt: float, thrust_n: float, tau_roll: float = 0.0, tau_pitch: float = 0.0, tau_yaw: float = 0.0
    ) -> None:
        """Advance one RK4 step of ``dt`` s; roll and yaw torques are ignored by this model."""
        p = self.preset
        if not (math.isfinite(thrust_n) and math.isfinite(tau_pitch)):
            raise ValueError(f"non-finite command: thrust_n={thrust_n}, tau_pitch={tau_pitch}")
        tmax = p.torque_max_nm
        uc = min(max(thrust_n, p.thrust_min_n), p.thrust_max_n)
        tc = min(max(tau_pitch, -tmax), tmax)
        s = self._s
        if p.motor_tau_s <= 0.0:
            s = (s[0], s[1], s[2], s[3], s[4], s[5], uc, tc)
        if self._wind is None:
            u = (uc, tc, 0.0, 0.0)
        else:
            wx, _, wup = self._wind.advance(dt)
            u = (uc, tc, wx, wup)
        f = planar_derivative
        h = 0.5 * dt
        x0, a0, t0, vx0, vz0, q0, f0, m0 = s
        k1 = f(s, u, p)
        k2 = f(
            (
                x0 + h * k1[0],
                a0 + h * k1[1],
                t0 + h * k1[2],
                vx0 + h * k1[3],
                vz0 + h * k1[4],
                q0 + h * k1[5],
                f0 + h * k1[6],
                m0 + h * k1[7],
            ),
            u,
            p,
        )
        k3 = f(
            (
                x0 + h * k2[0],
                a0 + h * k2[1],
                t0 + h * k2[2],
                vx0 + h * k2[3],
                vz0 + h * k2[4],
                q0 + h * k2[5],
                f0 + h * k2[6],
                m0 + h * k2[7],
            ),
            u,
            p,
        )
        k4 = f(
            (
                x0 + dt * k3[0],
                a0 + dt * k3[1],
                t0 + dt * k3[2],
                vx0 + dt * k3[3],
                vz0 + dt * k3[4],
                q0 + dt * k3[5],
                f0 + dt * k3[6],
                m0 + dt * k3[7],
            ),
            u,
            p,
        )
        w = dt / 6.0
        self._s = (
            x0 + w * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]),
            a0 + w * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
            t0 + w * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]),
            vx0 + w * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]),
            vz0 + w * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]),
            q0 + w * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5]),
            f0 + w * (k1[6] + 2.0 * (k2[6] + k3[6]) + k4[6]),
            m0 + w * (k1[7] + 2.0 * (k2[7] + k3[7]) + k4[7]),
        )
        self._truth = None

    def set_ground(self, alt: float) -> None:
        """Rest on the ground at ``alt``: level, no velocity; the motors keep their state."""
        s = self._s
        self._s = (s[0], float(alt), 0.0, 0.0, 0.0, 0.0, s[6], s[7])
        self._truth = None

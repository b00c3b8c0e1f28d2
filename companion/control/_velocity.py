"""The B.5 forward-speed loop shared by the attitude-mode controllers.

Thesis B.5: ``e_v = Vx_d - Vx``, ``cmd = Kp e_v + Ki int(e_v) + Kd de_v/dt`` (rectangular
integral, backward-difference derivative), clamped to the airframe's pitch limit (B.5: +-0.2 rad, the
thesis airframe's). B.5 has no ``-1/g`` factor
although eq. 4.8 does; we follow B.5 (the gains of Table 4.1 were tuned with it). The thesis
model accelerates forward with positive pitch (``xddot = +theta U/m``, B.3); in our convention
(``xddot = -sin(theta) U/m``, pitch positive nose up) nose-down speeds up, so the pitch we
command is the negative of B.5's.
"""

from __future__ import annotations


class VelocityLoop:
    """Forward speed -> pitch command (rad, our sign convention)."""

    def __init__(
        self,
        dt: float,
        kp: float,
        ki: float,
        kd: float,
        max_pitch: float,  # rad, the airframe's tilt limit (VehicleParams.max_pitch_rad)
        derivative_kick: bool = False,
    ):
        if dt <= 0:
            raise ValueError(f"VelocityLoop: dt must be > 0, got {dt}")
        self.dt = dt
        self.kp, self.ki, self.kd = kp, ki, kd
        self.max_pitch = max_pitch
        self.derivative_kick = derivative_kick
        self.reset()

    def reset(self) -> None:
        self._e_prev: float | None = None
        self._int = 0.0

    def update(self, speed_ref: float, vx: float) -> float:
        e = speed_ref - vx
        # B.5 starts from VelError = 0, which kicks the derivative on the first call; by default we
        # seed the previous error with the first one instead (no kick).
        e_prev = self._e_prev if self._e_prev is not None else (0.0 if self.derivative_kick else e)
        de = (e - e_prev) / self.dt
        self._int += e * self.dt
        self._e_prev = e
        cmd_b5 = self.kp * e + self.ki * self._int + self.kd * de
        cmd_b5 = min(max(cmd_b5, -self.max_pitch), self.max_pitch)
        return -cmd_b5

"""The B.5 forward-speed loop shared by the attitude-mode controllers.

Thesis B.5: ``e_v = Vx_d - Vx``, ``cmd = Kp e_v + Ki int(e_v) + Kd de_v/dt`` (rectangular
integral, backward-difference derivative), clamped to the airframe's pitch limit (B.5: +-0.2 rad, the
thesis airframe's). B.5 has no ``-1/g`` factor
although eq. 4.8 does; we follow B.5 (the gains of Table 4.1 were tuned with it). The thesis
model accelerates forward with positive pitch (``xddot = +theta U/m``, B.3); in our convention
(``xddot = -sin(theta) U/m``, pitch positive nose up) nose-down speeds up, so the pitch we
command is the negative of B.5's.

The gains are the airframe's (``speed_kp/ki/kd`` in its file and ``[vehicle]``); a file
without them gets B.5's (Kp 9, Ki 0, Kd 0.5, tuned on the thesis airframe and its +-0.2 rad limit).
On an airframe with a real tilt limit B.5's Kp of 9 rad per m/s drove the pitch from limit to limit
(the realistic quad: commanded pitch at its +-0.61 rad limit 79 % of a cruise over flat ground); its
file's 0.5 rad per m/s (crossover ~ Kp g = 5 /s, about the bandwidth of the autopilot's attitude loop
in the SITL) with Ki 0.1 for the drag trim tracks without it. The integral does not grow while the
command is at the limit in the direction of the error (no wind-up on a start from rest: the realistic
quad overshot to 10.6 m/s of 10 without this).
"""

from __future__ import annotations


class VelocityLoop:
    """Forward speed -> pitch command (rad, our sign convention)."""

    @classmethod
    def for_vehicle(
        cls, dt: float, vehicle, kp=None, ki=None, kd=None, derivative_kick=False
    ) -> VelocityLoop:
        """The loop with the gains given, each one not given (None) the vehicle's (``speed_kp/ki/kd``)."""
        own = (vehicle.speed_kp, vehicle.speed_ki, vehicle.speed_kd)
        gains = [g if g is not None else d for g, d in zip((kp, ki, kd), own, strict=True)]
        return cls(dt, *gains, vehicle.max_pitch_rad, derivative_kick)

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

    def carry(self, old: VelocityLoop) -> None:
        """Continue ``old``'s loop (its integral, its last error): the vehicle under a new thrust model."""
        self._e_prev, self._int = old._e_prev, old._int

    def update(self, speed_ref: float, vx: float) -> float:
        e = speed_ref - vx
        # B.5 starts from VelError = 0, which kicks the derivative on the first call; by default we
        # seed the previous error with the first one instead (no kick).
        e_prev = self._e_prev if self._e_prev is not None else (0.0 if self.derivative_kick else e)
        de = (e - e_prev) / self.dt
        self._e_prev = e
        i = self._int + e * self.dt
        raw = self.kp * e + self.ki * i + self.kd * de
        cmd_b5 = min(max(raw, -self.max_pitch), self.max_pitch)
        if self.ki == 0.0 or raw == cmd_b5 or (raw > cmd_b5) != (e > 0.0):
            self._int = i  # no wind-up: held while at the limit in the error's direction
        return -cmd_b5

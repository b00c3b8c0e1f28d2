"""``pid``: the thesis PID altitude + forward-speed controller (Table 4.1, eqs. 4.5-4.8, B.4, B.5).

Altitude (B.4): ``e = alt_ref - alt``, derivative by backward difference, trapezoidal integral,
``U = m (g + Kp e + Ki int(e) + Kd de/dt)`` (eq. 4.6; B.4 adds ``g`` without ``m``, the same for
the thesis's m = 1). Clamped to ``[thrust_min_n, thrust_max_n]`` when ``thrust_limits`` (the
thesis "with constraints"), otherwise unclamped (it may go negative; the vehicle then clamps
physically). Forward speed: the B.5 loop (see ``_velocity``).

Deviations from B.4/B.5, all optional:
* B.4/B.5 start from a zero previous error, so a non-zero first error kicks the derivative
  (``Kd e/dt``). By default the first error seeds the previous one (no kick, and the first
  trapezoid is ``e dt``); ``derivative_kick=True`` restores B.4 exactly.
* The controller assumes it is called once every ``dt`` (the thesis's fixed step); ``t`` is only
  stamped on the command.
* No anti-windup (as the thesis).
The thesis's pitch attitude loop (Kd = 0.01) runs in the autopilot, not here: we command pitch.
"""

from __future__ import annotations

from companion.control._velocity import VelocityLoop
from companion.control.base import CONTROLLERS, VehicleParams
from companion.messages import Command, Plan, VehicleState


@CONTROLLERS.register("pid", "thesis PID (Table 4.1): thrust + pitch")
class PidController:
    """Thesis PID (Table 4.1): thrust from altitude error, pitch from the B.5 speed loop."""

    name = "pid"
    mode = "attitude"

    def __init__(
        self,
        vehicle: VehicleParams,
        dt: float = 0.01,
        thrust_limits: bool = True,
        kp: float = 13.8,
        ki: float = 8.27,
        kd: float = 6.07,
        vel_kp: float | None = None,
        vel_ki: float | None = None,
        vel_kd: float | None = None,
        derivative_kick: bool = False,
    ):
        if dt <= 0:
            raise ValueError(f"pid: dt must be > 0, got {dt}")
        self.vehicle = vehicle
        self.dt = dt
        self.thrust_limits = thrust_limits
        self.kp, self.ki, self.kd = kp, ki, kd
        self.derivative_kick = derivative_kick
        self.velocity = VelocityLoop.for_vehicle(dt, self.vehicle, vel_kp, vel_ki, vel_kd, derivative_kick)
        self.reset()

    def reset(self) -> None:
        self._e_prev: float | None = None
        self._int = 0.0
        self.velocity.reset()

    def carry_state(self, old: PidController) -> None:
        """Continue ``old``'s flight under this controller's new thrust model (``Pipeline.set_vehicle``)."""
        self._e_prev, self._int = old._e_prev, old._int
        self.velocity.carry(old.velocity)

    def thrust(self, alt_ref: float, alt: float) -> float:
        """One B.4 step: the thrust (N) for this cycle."""
        e = alt_ref - alt
        e_prev = self._e_prev if self._e_prev is not None else (0.0 if self.derivative_kick else e)
        de = (e - e_prev) / self.dt
        self._int += (e + e_prev) * self.dt / 2.0
        self._e_prev = e
        v = self.vehicle
        u = v.mass_kg * (v.g + self.kp * e + self.ki * self._int + self.kd * de)
        if self.thrust_limits:
            u = min(max(u, v.thrust_min_n), v.thrust_max_n)
        return u

    def update(self, t: float, state: VehicleState, plan: Plan) -> Command:
        u = self.thrust(plan.alt_ref, state.alt)
        pitch = self.velocity.update(plan.speed_ref, state.vx)
        return Command(t=t, mode="attitude", thrust_n=u, pitch=pitch, controller=self.name)

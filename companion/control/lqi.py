"""``lqi``: LQR with integral action (eqs. 4.14-4.19, B.2 ``lqi``), gains from scipy's CARE.

Matlab ``lqi(sys, Q, R)`` augments ``x' = Ax + Bu, y = Cx`` with ``xi' = r - y`` and returns
``K`` of ``u = -K [x; xi]`` minimising ``int(z'Qz + u'Ru)``, ``z = [x; xi]``. The augmented
system is ``[A 0; -C 0], [B; 0]``; ``K = R^-1 B_a' P`` with ``P`` from the continuous ARE.
With B.2's numbers:

* altitude, ``x = [z, zdot]``, ``A = [0 1; 0 0]``, ``B = [0; 1/m]``, ``Q = diag(0.01, 0.01, 1e4)``,
  ``R = 10``: ``K_Z = [20.0002, 6.3247, -31.6228]``;
* pitch & speed, B.2's 4-state ``[theta, x, thetadot, vx]`` with Matlab's ``+g`` (``vx' = g theta``)
  and output ``vx``; ``minreal`` removes the unobservable position ``x`` keeping the order
  ``[theta, thetadot, vx]``, ``B = [0; 1/Iyy; 0]``, ``Q = diag(100, 10, 10, 1000)``, ``R = 10``:
  ``K_pitch&x = [10.1344, 1.0201, 4.6564, -10]``.

Thrust: ``U = m g + u`` with ``u = -K_Z [alt - a0, vz - vz0, xi]``, ``xi' = alt_ref - alt``,
clamped to the thrust limits when ``thrust_limits``. ``form="thesis"`` (default) replicates B.1
case 2: the state is taken about a fixed point (B.1 subtracts the constant 40 m = the start
altitude; we use the first state's altitude) and only the integrator carries the reference (an
I-PD structure: no proportional kick on a reference step, so a 5 m step stays inside the thrust
limits). ``form="error"`` uses ``a0 = alt_ref``, ``vz0 = climb_ref``: a 5 m step then asks
``20 * 5 = 100`` N at once, saturates, and needs the conditional anti-windup we add to that form
only (the integrator is frozen while the thrust is clamped and the error pushes further out).
B.2's 4-state matrix multiplies by ``m`` nowhere: with ``m != 1`` we add ``m g``, which is the same
for m = 1.

Forward speed: the pitch&x LQI outputs a pitch *torque*; a companion computer can only send
attitude (and rate) targets over MAVLink (SET_ATTITUDE_TARGET has no torque field) and the
autopilot closes the attitude loop itself, so we use the B.5 speed->pitch loop for forward speed.
The pitch&x gains are still computed and exposed (``pitch_gains``) and tested.
"""

from __future__ import annotations

import numpy as np

from companion.control._velocity import VelocityLoop
from companion.control.base import CONTROLLERS, VehicleParams
from companion.messages import Command, Plan, VehicleState


def lqi_gain(a: np.ndarray, b: np.ndarray, c: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Matlab ``lqi``: gain ``K`` (1 x n+1) of ``u = -K [x; xi]``, ``xi' = r - y``."""
    a, b, c = np.atleast_2d(a), np.atleast_2d(b), np.atleast_2d(c)
    n, ny = a.shape[0], c.shape[0]
    aa = np.block([[a, np.zeros((n, ny))], [-c, np.zeros((ny, ny))]])
    ba = np.vstack([b, np.zeros((ny, b.shape[1]))])
    r = np.atleast_2d(r)
    from scipy.linalg import solve_continuous_are  # here: scipy.linalg costs ~0.2 s to import

    p = solve_continuous_are(aa, ba, q, r)
    return np.linalg.solve(r, ba.T @ p)


def altitude_gains(mass_kg: float = 1.0, q=(0.01, 0.01, 10000.0), r: float = 10.0) -> np.ndarray:
    """K_Z (3,) for ``[z, zdot, xi]`` (B.2: [20.0002, 6.3247, -31.6228])."""
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [1.0 / mass_kg]])
    c = np.array([[1.0, 0.0]])
    return lqi_gain(a, b, c, np.diag(q), np.array([[r]]))[0]


def pitch_gains(
    iyy: float = 0.002, g: float = 9.8, q=(100.0, 10.0, 10.0, 1000.0), r: float = 10.0
) -> np.ndarray:
    """K_pitch&x (4,) for ``[theta, thetadot, vx, xi]`` (B.2: [10.1344, 1.0201, 4.6564, -10]).

    B.2's system after ``minreal`` (position x removed), with Matlab's ``vx' = +g theta``.
    """
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [g, 0.0, 0.0]])
    b = np.array([[0.0], [1.0 / iyy], [0.0]])
    c = np.array([[0.0, 0.0, 1.0]])
    return lqi_gain(a, b, c, np.diag(q), np.array([[r]]))[0]


@CONTROLLERS.register("lqi", "LQR + integral (eqs. 4.14-4.19), CARE gains: thrust + pitch")
class LqiController:
    """LQI altitude (K_Z from the CARE) + B.5 speed->pitch loop."""

    name = "lqi"
    mode = "attitude"

    def __init__(
        self,
        vehicle: VehicleParams,
        dt: float = 0.01,
        thrust_limits: bool = True,
        q=(0.01, 0.01, 10000.0),
        r: float = 10.0,
        form: str = "thesis",
        vel_kp: float | None = None,
        vel_ki: float | None = None,
        vel_kd: float | None = None,
    ):
        if dt <= 0:
            raise ValueError(f"lqi: dt must be > 0, got {dt}")
        if form not in ("error", "thesis"):
            raise ValueError(f"lqi: form must be 'error' or 'thesis', got {form!r}")
        self.vehicle = vehicle
        self.dt = dt
        self.thrust_limits = thrust_limits
        self.form = form
        self.k_z = altitude_gains(self.vehicle.mass_kg, q, r)
        self.k_pitch = pitch_gains(self.vehicle.iyy, self.vehicle.g)
        self.velocity = VelocityLoop.for_vehicle(dt, self.vehicle, vel_kp, vel_ki, vel_kd)
        self.reset()

    def reset(self) -> None:
        self._xi = 0.0
        self._alt0: float | None = None
        self.velocity.reset()

    def carry_state(self, old: LqiController) -> None:
        """Continue ``old``'s flight under this controller's new thrust model (``Pipeline.set_vehicle``)."""
        self._xi, self._alt0 = old._xi, old._alt0
        self.velocity.carry(old.velocity)

    def thrust(self, alt_ref: float, climb_ref: float, alt: float, vz: float) -> float:
        if self._alt0 is None:
            self._alt0 = alt
        if self.form == "error":
            dz, dv = alt - alt_ref, vz - climb_ref
        else:
            dz, dv = alt - self._alt0, vz
        v = self.vehicle
        # B.1 case 2 uses the integral *before* this cycle's error is added (forward Euler).
        u = -(self.k_z[0] * dz + self.k_z[1] * dv + self.k_z[2] * self._xi)
        thrust = v.mass_kg * v.g + u
        e = alt_ref - alt
        if self.thrust_limits:
            clamped = min(max(thrust, v.thrust_min_n), v.thrust_max_n)
            frozen = self.form == "error" and clamped != thrust and (e > 0) == (thrust > clamped)
            thrust = clamped
        else:
            frozen = False
        if not frozen:
            self._xi += e * self.dt
        return thrust

    def update(self, t: float, state: VehicleState, plan: Plan) -> Command:
        u = self.thrust(plan.alt_ref, plan.climb_ref, state.alt, state.vz_up)
        pitch = self.velocity.update(plan.speed_ref, state.vx)
        return Command(t=t, mode="attitude", thrust_n=u, pitch=pitch, controller=self.name)

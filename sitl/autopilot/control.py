"""The emulated autopilot's own inner loops: the thesis PID (Table 4.1, Appendix B.4/B.5), thrust-limited.

Pure and I/O-free. Units SI, pitch positive nose up, our sign convention ``xddot = -sin(theta) U / m``
(the thesis Matlab has ``+``; so the pitch command here is the negated B.5 output).

* Altitude (eq. 4.6, B.4): ``U = m (g + Kp e + Ki int(e) + Kd de/dt)`` clamped to the preset's thrust range.
  ``de/dt`` is taken as ``climb_ff - vz_up`` (derivative on measurement plus the target's rate) instead of the
  B.4 finite difference of the error, so 100 Hz setpoint steps do not kick the thrust to its limit; for a
  constant target both are the same. ``accel_ff`` [m/s^2] is the target's own acceleration (zero except
  while the autopilot shapes a far position target). The integral is the B.4 trapezoid, frozen while the
  output saturates in the direction the error pushes (anti-windup), and reset on the ground.
* Velocity (B.5): ``theta_c = -clamp(Kp e_v + Kd de_v/dt, +-tilt_max)``, B.5's finite-difference derivative.
* Pitch attitude (B.4): ``tau = Kd_att * d(theta_c - theta)/dt`` with Kd_att = 0.01 N m s for the thesis
  airframe (Iyy = 0.002); for another airframe Kd_att scales with Iyy so the loop keeps its 5 rad/s
  bandwidth. Clamped to the preset's torque limit.
* Pitch integrator (what ArduCopter's ATC_RAT_PIT_I and PX4's MC_PITCHRATE_I give their rate loops): a
  steady torque the loop does not command (a weak motor, an offset centre of mass) is integrated out. The
  thesis loop above is derivative-only -- no angle stiffness -- so the real autopilots' integrator of the
  rate error would act here as an angle spring of I/P = 1 1/s (ATC_RAT_PIT_P = ATC_RAT_PIT_I = 0.135),
  far too weak to hold the 0.17 N m of a front rotor at 80 % on the realistic quad within its 35 deg tilt.
  So the integrator integrates the rate error the loop's own torque does not explain: each physics step,
  ``Iyy * (change of the measured pitch rate) / dt - (torque commanded)`` is the unexplained torque, and
  the integral state follows it at ``1 / INTEGRATOR_TAU_S`` and is subtracted from the output (a
  disturbance observer: in a flight without disturbance it stays 0 and the thesis loop is unchanged).
  As the autopilots do it: bounded (ArduPilot's ATC_RAT_PIT_IMAX 0.5 of the full output, here of the
  torque limit), frozen while the output saturates (anti-windup: ArduPilot's AC_PID ``limit`` flag, PX4's
  saturation flags) and reset on the ground (ArduPilot resets the rate I terms while landed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

THESIS_IYY = 0.002  # kg m^2, the airframe the Table 4.1 gains were tuned on (B.2)


@dataclass(frozen=True, slots=True)
class PidGains:
    kp: float
    ki: float
    kd: float


ALTITUDE_GAINS = PidGains(13.8, 8.27, 6.07)  # Table 4.1 "Altitude" (1/s^2, 1/s^3, 1/s)
VELOCITY_GAINS = PidGains(9.0, 0.0, 0.5)  # Table 4.1 "Horizontal velocity" (rad s/m, -, rad s^2/m)
# Both horizontal axes in the 6-DOF physics (the thesis's planar model has only B.5's north axis):
# ArduCopter's horizontal velocity PID defaults, PSC_VELXY_P 2.0, _I 1.0, _D 0.5 (m/s^2 per m/s, per m, per
# m/s^2), as tilt (rad) per m/s: / g. B.5's Kp of 9 rad per m/s drives the realistic quad's pitch from limit
# to limit (+-35 deg even in a hover); at a yaw off north that swing is half roll, and the vehicle flipped.
HORIZONTAL_GAINS_6DOF = PidGains(2.0 / 9.81, 1.0 / 9.81, 0.5 / 9.81)
ATTITUDE_GAINS = PidGains(0.0, 0.0, 0.01)  # Table 4.1 "Attitude" (N m s, for Iyy = 0.002)
INTEGRAL_LIMIT = 5.0  # m s, bound on the altitude integral so a long saturation cannot wind it up
INTEGRATOR_TAU_S = 0.1  # s, how fast the pitch integrator takes up an unexplained torque
INTEGRATOR_IMAX = 0.5  # of the torque limit: ATC_RAT_PIT_IMAX (ArduCopter's default 0.5 of full output)
UNEXPLAINED_EPS_NM = 1e-9  # N m: below this the rounding of the physics step, not a torque


def clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


class AltitudeController:
    """Altitude target [m] (+ climb feed-forward [m/s]) -> total thrust [N]."""

    def __init__(
        self,
        mass_kg: float,
        g: float,
        thrust_min_n: float,
        thrust_max_n: float,
        gains: PidGains = ALTITUDE_GAINS,
    ):
        self.m, self.g = mass_kg, g
        self.u_min, self.u_max = thrust_min_n, thrust_max_n
        self.k = gains
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0  # m s
        self._e_old = None

    def update(
        self, dt: float, alt_target: float, climb_ff: float, alt: float, vz_up: float, accel_ff: float = 0.0
    ) -> float:
        k = self.k
        e = alt_target - alt
        e_old = e if self._e_old is None else self._e_old
        self._e_old = e
        new_int = self.integral + (e + e_old) * dt * 0.5
        a = k.kp * e + k.kd * (climb_ff - vz_up) + accel_ff
        u = self.m * (self.g + a + k.ki * new_int)
        if (u < self.u_max or e < 0.0) and (u > self.u_min or e > 0.0):
            self.integral = clamp(new_int, -INTEGRAL_LIMIT, INTEGRAL_LIMIT)
        u = self.m * (self.g + a + k.ki * self.integral)
        return clamp(u, self.u_min, self.u_max)


class VelocityController:
    """Forward velocity target [m/s] -> pitch command [rad], clamped to the tilt limit (B.5)."""

    def __init__(self, tilt_max_rad: float, gains: PidGains = VELOCITY_GAINS):
        self.tilt = tilt_max_rad
        self.k = gains
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0
        self._e_old = None

    def update(self, dt: float, vx_target: float, vx: float) -> float:
        k = self.k
        e = vx_target - vx
        e_old = e if self._e_old is None else self._e_old
        self._e_old = e
        self.integral += e * dt
        cmd = k.kp * e + k.kd * (e - e_old) / dt + k.ki * self.integral
        return -clamp(cmd, -self.tilt, self.tilt)


class AttitudeController:
    """Angle command [rad] -> body torque [N m] (B.4: derivative of the angle error only), clamped."""

    def __init__(
        self,
        inertia: float,
        torque_max_nm: float,
        gains: PidGains = ATTITUDE_GAINS,
        motor_tau_s: float = 0.0,
        angle_p_per_s: float = 0.0,
    ):
        """``motor_tau_s``: the motors' first-order lag (the commanded torque reaches the airframe so).
        ``angle_p_per_s``: the angle stiffness (ArduCopter's ATC_ANG_PIT_P): the derivative law drives the
        pitch rate toward the command's, and this adds a rate of ``angle_p_per_s`` x the angle error, so an
        offset the vehicle picked up by itself (a gust, the unpowered gap of a reset in flight) decays at
        that rate; 0 is the thesis's law (B.4), which keeps such an offset for good."""
        scale = inertia / THESIS_IYY
        self.kp, self.kd = gains.kp * scale + gains.kd * scale * angle_p_per_s, gains.kd * scale
        self.inertia = inertia
        self.motor_tau = motor_tau_s
        self._lag_dt, self._lag_a = 0.0, 0.0  # the step the lag factor exp(-dt / motor_tau_s) is for
        self.tau_max = torque_max_nm
        self.i_max = INTEGRATOR_IMAX * torque_max_nm
        self.reset()

    def reset(self) -> None:
        self._e_old = None
        self._owed = 0.0  # N m s, angular impulse the torque limit held back
        self.reset_integrator()

    def boot(self, rate: float) -> None:
        """A new boot of the loop in flight, the vehicle pitching at ``rate`` [rad/s] (a watchdog reset's).

        The B.4 law is an angle P of ``kd / inertia`` (5 1/s) written in its derivative form: with
        ``I theta'' = kd d(theta_c - theta)/dt`` integrated, ``I theta' = kd (theta_c - theta) + C``, and
        the constant ``C`` is 0 only because the flight starts at rest on its command (the trim). A loop
        that starts in flight from nothing takes its first error as the zero of that integral: ``C`` is then
        ``I rate - kd e`` and the vehicle holds ``theta_c - C / kd`` for good (after the reset in the
        reboot flight: +5.3 deg against the -11.5 deg sent). ArduCopter's attitude controller on any boot
        turns the angle error into a rate target and its rate loop drives the measured rate to it; so
        does this: the first step's derivative reference is set so that it gives ``I rate' = kd e``
        (``C = 0``), the torque limit delivering what it cuts off in the next steps (``_owed``)."""
        self.reset()
        if self.kd > 0.0:
            self._e_old = self.inertia * rate / self.kd

    def reset_integrator(self) -> None:
        self.integrator = 0.0  # N m, the unexplained torque taken up (subtracted from the output)
        self._rate_old: float | None = None
        self._out_old = 0.0
        self._lagged = 0.0  # N m, the torque the motors deliver (the command through their lag)
        self._saturated = False

    def update(self, dt: float, angle_cmd: float, angle: float, rate: float | None = None) -> float:
        """``rate``: the measured pitch rate [rad/s] (the integrator's input; None: no integrator)."""
        e = angle_cmd - angle
        e_old = e if self._e_old is None else self._e_old
        self._e_old = e
        if rate is not None:
            u, lagged, lag = self._out_old, self._lagged, self.motor_tau
            if lag > 0.0:  # the motors' torque over the step (exact for a first-order lag)
                if dt != self._lag_dt:
                    self._lag_dt, self._lag_a = dt, math.exp(-dt / lag)
                a = self._lag_a
                delivered = u + (lagged - u) * lag / dt * (1.0 - a)
                self._lagged = u + (lagged - u) * a
            else:
                delivered = self._lagged = u
            if self._rate_old is not None and not self._saturated:
                seen = self.inertia * (rate - self._rate_old) / dt - delivered  # N m, not commanded
                if abs(seen) < UNEXPLAINED_EPS_NM:
                    seen = 0.0
                i = self.integrator + (-seen - self.integrator) * min(1.0, dt / INTEGRATOR_TAU_S)
                self.integrator = clamp(i, -self.i_max, self.i_max)
            self._rate_old = rate
        tau = self.kp * e + self.kd * (e - e_old) / dt + self._owed / dt + self.integrator
        out = clamp(tau, -self.tau_max, self.tau_max)
        self._saturated = out != tau
        # A derivative-only law answers a change of the error once: what the torque limit cut off is
        # never asked again, so a step larger than tau_max dt / kd would leave the angle short of the
        # command for good. The cut-off impulse is delivered in the next steps instead (0 unsaturated).
        self._owed = (tau - out) * dt
        self._out_old = out
        return out


class RateDamper:
    """Level-and-hold for the axes the thesis does not control (roll, yaw in the 6-DOF model): PD on angle."""

    def __init__(self, inertia: float, torque_max_nm: float, bandwidth: float = 8.0):
        self.kp = inertia * bandwidth * bandwidth
        self.kd = 2.0 * 0.8 * inertia * bandwidth
        self.tau_max = torque_max_nm

    def update(self, angle_cmd: float, angle: float, rate: float) -> float:
        return clamp(self.kp * (angle_cmd - angle) - self.kd * rate, -self.tau_max, self.tau_max)

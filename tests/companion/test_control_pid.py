import dataclasses
import math

import pytest

from companion.control import CONTROLLERS, VehicleParams
from companion.messages import Plan, VehicleState
from tests.companion._closed_loop import altitude_step, overshoot_and_settling

THESIS = VehicleParams.load("thesis")  # the thesis airframe's model (sitl/presets/thesis.toml)


def _st(alt, vx=10.0):
    return VehicleState(t=0.0, x=0.0, alt=alt, vx=vx, vz_up=0.0)


def test_first_outputs_for_a_known_error_sequence():
    c = CONTROLLERS.create("pid", vehicle=THESIS, dt=0.01, thrust_limits=False)
    plan = Plan(t=0.0, alt_ref=45.0)
    # e = 5, 4.9, 4.7: U = m (g + Kp e + Ki int + Kd de), trapezoidal int, backward difference
    u1 = c.update(0.0, _st(40.0), plan).thrust_n
    u2 = c.update(0.01, _st(40.1), plan).thrust_n
    u3 = c.update(0.02, _st(40.3), plan).thrust_n
    assert u1 == pytest.approx(9.8 + 13.8 * 5 + 8.27 * 0.05)
    assert u2 == pytest.approx(9.8 + 13.8 * 4.9 + 8.27 * 0.0995 + 6.07 * -10.0)
    assert u3 == pytest.approx(9.8 + 13.8 * 4.7 + 8.27 * 0.1475 + 6.07 * -20.0)  # -45.52: negative
    assert u3 < 0


def test_with_limits_the_thrust_is_clamped_and_b4_derivative_kick_on_request():
    c = CONTROLLERS.create("pid", vehicle=THESIS, dt=0.01, thrust_limits=True, derivative_kick=True)
    plan = Plan(t=0.0, alt_ref=45.0)
    assert c.update(0.0, _st(40.0), plan).thrust_n == 100.0  # 9.8 + 69 + 0.21 + 6.07 * 500 -> 100
    c = CONTROLLERS.create("pid", vehicle=THESIS, dt=0.01, thrust_limits=True)
    c.update(0.0, _st(40.0), plan)
    c.update(0.01, _st(40.1), plan)
    assert c.update(0.02, _st(40.3), plan).thrust_n == 0.0
    heavy = CONTROLLERS.create(
        "pid", vehicle=dataclasses.replace(THESIS, mass_kg=2.0), dt=0.01, thrust_limits=False
    )
    assert heavy.update(0.0, _st(40.0), Plan(t=0.0, alt_ref=40.0)).thrust_n == pytest.approx(2 * 9.8)


def test_pitch_from_the_b5_speed_loop_with_our_sign():
    c = CONTROLLERS.create("pid", vehicle=THESIS, dt=0.01)
    plan = Plan(t=0.0, alt_ref=40.0, speed_ref=10.0)
    # too slow -> nose down (negative pitch) to accelerate (xddot = -g theta)
    assert c.update(0.0, _st(40.0, vx=9.99), plan).pitch == pytest.approx(-9 * 0.01)
    # e 0.01 -> 0.009: B.5 = 9 * 0.009 + 0.5 * (-0.1) = 0.031
    assert c.update(0.01, _st(40.0, vx=9.991), plan).pitch == pytest.approx(-0.031)
    assert c.update(0.02, _st(40.0, vx=5.0), plan).pitch == -0.2  # clamped to 0.2 rad
    cmd = c.update(0.03, _st(40.0, vx=15.0), plan)
    assert cmd.pitch == 0.2 and cmd.mode == "attitude" and cmd.controller == "pid"


def test_step_response_settles():
    zs, us = altitude_step(CONTROLLERS.create("pid", vehicle=THESIS, dt=0.01), seconds=10.0)
    over, settle = overshoot_and_settling(zs, 45.0)
    assert zs[-1] == pytest.approx(45.0, abs=0.01)
    assert 1.0 < over < 2.0  # measured 1.50 m with the 0..100 N limits
    assert settle < 4.5  # measured 3.61 s to +-0.1 m
    assert us.min() >= 0.0 and us.max() <= 100.0


def test_the_speed_loop_integral_does_not_wind_up_at_the_tilt_limit():
    from companion.control._velocity import VelocityLoop

    # a start from rest to 10 m/s, xddot = -g tan(pitch) against 0.3 N/(m/s) of drag on 1.5 kg (the
    # realistic quad): the pitch sits at the 0.61 rad limit while the error is large
    def fly(loop, seconds=20.0, dt=0.01):
        v, top = 0.0, 0.0
        for _ in range(int(seconds / dt)):
            pitch = loop.update(10.0, v)
            v += (-9.81 * math.tan(pitch) - 0.3 / 1.5 * v) * dt
            top = max(top, v)
        return v, top

    v, top = fly(VelocityLoop(0.01, 0.5, 0.1, 0.0, 0.61))
    assert v == pytest.approx(10.0, abs=0.05) and top < 10.1  # measured: 9.99 after 20 s, never above

    # integrating while saturated (the plain B.5 sum) overshoots: the wind-up the clamp-hold prevents
    class Plain(VelocityLoop):
        def update(self, speed_ref, vx):
            e = speed_ref - vx
            self._int += e * self.dt
            return -min(max(self.kp * e + self.ki * self._int, -self.max_pitch), self.max_pitch)

    assert fly(Plain(0.01, 0.5, 0.1, 0.0, 0.61))[1] > 10.3  # measured: 11.08 m/s
    # with Ki 0 (B.5's gains) the integral never matters: the thesis's commands are unchanged
    b5 = VelocityLoop(0.01, 9.0, 0.0, 0.5, 0.2)
    assert b5.update(10.0, 9.99) == pytest.approx(-9 * 0.01)

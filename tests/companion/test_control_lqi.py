import numpy as np
import pytest

from companion.control import CONTROLLERS, VehicleParams
from companion.control.lqi import altitude_gains, pitch_gains
from companion.messages import Plan, VehicleState
from tests.companion._closed_loop import altitude_step, overshoot_and_settling

THESIS = VehicleParams.load("thesis")  # the thesis airframe's model (sitl/presets/thesis.toml)


def test_b2_gains_to_four_decimals():
    np.testing.assert_allclose(np.round(altitude_gains(1.0), 4), [20.0002, 6.3247, -31.6228], atol=1e-12)
    k_px = np.round(pitch_gains(0.002, 9.8), 4)
    np.testing.assert_allclose(k_px, [10.1344, 1.0201, 4.6564, -10.0], atol=1e-12)


def test_controller_uses_k_z_for_thrust():
    c = CONTROLLERS.create("lqi", vehicle=THESIS, dt=0.01, thrust_limits=False)
    np.testing.assert_allclose(c.k_z, altitude_gains(1.0))
    plan = Plan(t=0.0, alt_ref=45.0)
    st = VehicleState(t=0.0, x=0.0, alt=40.0, vx=10.0, vz_up=0.5)
    # thesis form: state about the first altitude, the integral (still 0) carries the reference
    assert c.update(0.0, st, plan).thrust_n == pytest.approx(9.8 - c.k_z[1] * 0.5)
    # next cycle: xi = 5 * 0.01
    st2 = VehicleState(t=0.01, x=0.0, alt=40.1, vx=10.0, vz_up=0.5)
    expect = 9.8 - (c.k_z[0] * 0.1 + c.k_z[1] * 0.5 + c.k_z[2] * 0.05)
    assert c.update(0.01, st2, plan).thrust_n == pytest.approx(expect)
    e = CONTROLLERS.create("lqi", vehicle=THESIS, dt=0.01, thrust_limits=False, form="error")
    assert e.update(0.0, st, plan).thrust_n == pytest.approx(9.8 + e.k_z[0] * 5 - e.k_z[1] * 0.5)


def test_step_response_settles_within_limits():
    zs, us = altitude_step(CONTROLLERS.create("lqi", vehicle=THESIS, dt=0.01), seconds=10.0)
    over, settle = overshoot_and_settling(zs, 45.0)
    assert zs[-1] == pytest.approx(45.0, abs=0.01)
    assert over < 0.6  # measured 0.43 m
    assert settle < 3.0  # measured 2.10 s
    assert us.min() >= 0.0 and us.max() <= 100.0
    err_form = CONTROLLERS.create("lqi", vehicle=THESIS, dt=0.01, form="error")
    zs, _ = altitude_step(err_form, seconds=10.0)
    assert zs[-1] == pytest.approx(45.0, abs=0.01)

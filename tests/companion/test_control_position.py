import pytest

from companion.control import CONTROLLERS, VehicleParams
from companion.messages import Plan, VehicleState

THESIS = VehicleParams.load("thesis")  # the thesis airframe's model (sitl/presets/thesis.toml)


def test_position_command_carries_the_plan_and_a_bounded_carrot():
    c = CONTROLLERS.create("position", vehicle=THESIS, dt=0.01, max_lead_m=3.0)
    plan = Plan(t=0.0, alt_ref=42.0, climb_ref=1.5, speed_ref=10.0)
    cmd = c.update(0.0, VehicleState(t=0.0, x=5.0, alt=40.0, vx=10.0, vz_up=0.0), plan)
    assert (cmd.mode, cmd.alt, cmd.climb, cmd.vx, cmd.x) == ("position", 42.0, 1.5, 10.0, 5.0)
    cmd = c.update(0.1, VehicleState(t=0.1, x=5.5, alt=40.0, vx=10.0, vz_up=0.0), plan)
    assert cmd.x == pytest.approx(6.0)  # 5 + 10 m/s * 0.1 s
    cmd = c.update(1.1, VehicleState(t=1.1, x=6.0, alt=40.0, vx=0.0, vz_up=0.0), plan)
    assert cmd.x == pytest.approx(9.0)  # would be 16: kept within 3 m of a held-back vehicle
    assert cmd.thrust_n is None and cmd.pitch is None


def test_importing_the_package_registers_every_controller():
    assert set(CONTROLLERS.names()) >= {"pid", "lqi", "mpc", "position"}
    for n in ("pid", "lqi", "mpc"):
        assert CONTROLLERS.create(n, vehicle=THESIS, dt=0.01).mode == "attitude"

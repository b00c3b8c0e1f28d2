"""The pipeline on its own: one pure control cycle per step, no link, no log."""

import math

import pytest

from companion.config import load_config
from companion.messages import Attitude, Position, RangeSample
from companion.pipeline import CycleInputs, Pipeline, StartCheckError, vehicle_state

TILT = math.radians(45.0)


def flown(pipe, n=100, alt=40.0, ground=0.0):
    """``n`` reports 10 ms apart at 10 m/s, level, over flat ground: the beam sees ``ground``."""
    res = None
    for i in range(n):
        t, x = 0.01 * i, 0.1 * i
        att = Attitude(t=t, roll=0.0, pitch=0.0, yaw=0.0)
        pos = Position(t=t, x=x, y=0.0, z=-alt, vx=10.0, vy=0.0, vz=0.0)
        d = (alt - ground) / math.cos(TILT)
        sample = RangeSample(
            t=t, distance_m=d, min_m=0.2, max_m=70.0, beam_body=(math.sin(TILT), 0.0, math.cos(TILT))
        )
        pipe.on_range(sample, att, pos)
        res = pipe.step(t, CycleInputs(vehicle_state(pos, att)))
    return res


THESIS = {"airframe": "thesis"}  # the numbers these tests check are the thesis airframe's


def test_the_same_inputs_give_the_same_cycle():
    cfg = load_config(None, {"planner": {"name": "qp"}, "controller": {"name": "mpc"}, "vehicle": THESIS})
    a, b = flown(Pipeline(cfg)), flown(Pipeline(cfg))
    assert a.command == b.command and a.plan.alt_ref == b.plan.alt_ref
    # level at the clearance over flat ground: the plan holds 40 m, the thrust is about hover (1 kg, 9.8)
    assert a.plan.alt_ref == pytest.approx(40.0, abs=0.5) and a.decision.state == "nominal"
    assert a.command.thrust_n == pytest.approx(9.8, abs=1.0)
    assert a.speed_scale == pytest.approx(1.0) and a.plan.speed_ref == pytest.approx(10.0)


def test_holding_flies_no_forward_speed():
    cfg = load_config(None, {"planner": {"name": "qp"}, "controller": {"name": "mpc"}, "vehicle": THESIS})
    pipe = Pipeline(cfg)
    flown(pipe)
    vs = vehicle_state(Position(t=1.0, x=10.0, y=0.0, z=-40.0, vx=10.0, vy=0.0, vz=0.0), None)
    res = pipe.step(1.0, CycleInputs(vs, holding=True))
    assert res.speed_scale == 0.0 and res.plan.speed_ref == 0.0
    assert res.decision.speed_scale > 0.0  # the safety's own slow-down is still what it was


def test_start_check_refuses_a_clearance_beyond_the_range():
    cfg = load_config(None, {"mission": {"clearance_m": 60.0}})  # 60 m at 45 deg needs 85 m of 70 m
    with pytest.raises(StartCheckError, match="needs a range"):
        Pipeline(cfg)


def test_a_calibrated_model_rebuilds_the_stages_with_its_tighter_limits():
    import dataclasses

    cfg = load_config(
        None, {"planner": {"name": "qp"}, "controller": {"name": "position"}, "vehicle": THESIS}
    )
    p = Pipeline(cfg)
    assert p.safety.cfg.max_climb_mps == 5.0 and p.planner.ctx.max_climb_mps == 5.0
    # PX4 SITL: MPC_Z_VEL_MAX_UP 3, MPC_Z_VEL_MAX_DN 1 (position mode: the autopilot enforces them)
    p.set_vehicle(dataclasses.replace(cfg.vehicle, max_climb_mps=3.0, max_descent_mps=1.0))
    assert (p.safety.cfg.max_climb_mps, p.safety.cfg.max_descent_mps) == (3.0, 1.0)
    assert (p.planner.ctx.max_climb_mps, p.planner.ctx.max_descent_mps) == (3.0, 1.0)
    # a model looser than the file does not loosen the config's limits
    p.set_vehicle(dataclasses.replace(cfg.vehicle, max_climb_mps=9.0))
    assert p.safety.cfg.max_climb_mps == 5.0


def test_the_thrust_band_follows_the_calibrated_model():
    import dataclasses

    cfg = load_config(None, {"controller": {"name": "mpc"}, "vehicle": THESIS})
    p = Pipeline(cfg)
    assert p.band == (6.0, 6.0) and p.vehicle.thrust_max_n == 100.0
    # hover throttle 0.5 on the 1 kg thesis model: 19.6 N at full throttle, the band 9.8 +- 6 N within it
    p.set_vehicle(dataclasses.replace(cfg.vehicle, thrust_max_n=19.6), band=(4.0, 5.0))
    assert p.band == (4.0, 5.0) and p.vehicle.thrust_max_n == 19.6
    v = p.controller.vehicle
    # within it as far as a target held 3 s (GUID_TIMEOUT) in level flight at 40 m allows: 30 m to the floor
    # leave 2.13 of the 5 m/s^2 down, 110 m to the ceiling all 4 up; the planner keeps the 1.2 margin
    from companion.safety.authority import held_accel_floor

    down = -held_accel_floor(0.0, 30.0, 3.0, 1.0)
    assert down == pytest.approx(2.13, abs=0.01)
    assert (v.thrust_min_n, v.thrust_max_n) == pytest.approx((9.8 - down, 9.8 + 4.0))  # m = 1 kg, within 19.6
    assert p.planner.ctx.max_vert_accel_mps2 == pytest.approx(down / 1.2)

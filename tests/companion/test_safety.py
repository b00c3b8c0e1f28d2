"""Safety: TER_MARGIN slow-down, clearance floor, loss never descends, failsafe, ceiling, start check."""

import math

import numpy as np
import pytest

from companion.filter import SensorHealth
from companion.messages import Plan, VehicleState
from companion.safety import Safety, SafetyConfig, speed_scale
from companion.terrain import TerrainMap

A45 = math.radians(45)
GOOD = SensorHealth(healthy=True, last_good_t=0.0, state="healthy", reason="ok")
LOST = SensorHealth(healthy=False, last_good_t=0.0, state="unhealthy", reason="no good reading for 1.01 s")


def ground(hill_at=None, hill_h=30.0):
    m = TerrainMap(behind_m=100.0)
    m.follow(100.0)
    for k in range(0, 1500):
        s = 20.0 + 0.1 * k
        m.add_hit(s, hill_h if hill_at is not None and abs(s - hill_at) < 5.0 else 0.0)
    return m


def vs(t=0.0, x=100.0, alt=40.0):
    return VehicleState(t=t, x=x, alt=alt, vx=10.0, vz_up=0.0)


def good_at(t):
    return SensorHealth(healthy=True, last_good_t=t, state="healthy", reason="ok")


@pytest.mark.parametrize(
    ("e", "scale"), [(0.0, 1.0), (5.0, 1.0), (7.5, 0.5), (-7.5, 0.5), (10.0, 0.01), (30.0, 0.01)]
)
def test_ter_margin_slow_down_formula(e, scale):
    assert speed_scale(e, 10.0, 0.01) == pytest.approx(scale)


def test_nominal_passes_the_plan_and_scales_speed():
    s = Safety(SafetyConfig(), 40.0, A45, 70.0)
    plan = Plan(t=1.0, alt_ref=47.5, climb_ref=1.0)
    d = s.check(1.0, vs(t=1.0), plan, good_at(1.0), ground())
    assert d.state == "nominal" and d.action is None and d.plan is plan
    assert d.speed_scale == pytest.approx(0.5)  # |e| = 7.5 with M = 10
    assert d.events == ()


def test_low_clearance_climbs_never_descends():
    s = Safety(SafetyConfig(min_clearance_m=10.0), 40.0, A45, 70.0)
    plan = Plan(t=1.0, alt_ref=5.0, climb_ref=-2.0)  # a planner gone wrong: descend toward the ground
    d = s.check(1.0, vs(t=1.0, alt=8.0), plan, good_at(1.0), ground())
    assert d.state == "low_clearance"
    assert d.plan.alt_ref == pytest.approx(12.0)  # ground 0 + min 10 + hysteresis 2 > current 8
    assert d.plan.climb_ref == 0.0
    assert d.events == ("safety nominal -> low_clearance: clearance 8.0 m < min 10.0 m: climb to 12.0 m",)
    d = s.check(2.0, vs(t=2.0, alt=11.0), plan, good_at(2.0), ground())  # inside the hysteresis band
    assert d.state == "low_clearance" and d.plan.alt_ref >= 12.0
    d = s.check(3.0, vs(t=3.0, alt=12.5), Plan(t=3.0, alt_ref=40.0), good_at(3.0), ground())
    assert d.state == "nominal" and d.events[0].startswith("safety low_clearance -> nominal")


def test_sensor_loss_climbs_over_highest_known_terrain_and_holds():
    s = Safety(SafetyConfig(safe_clearance_m=40.0), 40.0, A45, 70.0)
    terrain = ground(hill_at=150.0, hill_h=30.0)  # seen 50 m ahead
    d = s.check(1.0, vs(t=1.0, alt=40.0), Plan(t=1.0, alt_ref=20.0, climb_ref=-3.0), LOST, terrain)
    assert d.state == "sensor_lost" and d.action is None
    assert d.plan.alt_ref == pytest.approx(70.0)  # hill 30 + safe 40
    assert d.plan.climb_ref == pytest.approx(5.0)  # max climb
    assert d.speed_scale == 0.0
    assert "hold at 70.0 m (highest known terrain + safe clearance)" in d.events[0]


def test_sensor_loss_never_climbs_without_a_bound_whatever_the_plan():
    # the fly-away: the vehicle climbs away while the range is lost; the hold target must not
    # follow it up (it stays at the highest known terrain + safe clearance, or where the loss began)
    rng = np.random.default_rng(0)
    for known, bound in ((ground(), 0.0 + 40.0), (TerrainMap(), 40.0)):
        s = Safety(SafetyConfig(), 40.0, A45, 70.0)
        for i in range(500):
            alt = 40.0 + 0.5 * i  # climbing 50 m/s, up to 290 m
            plan = Plan(t=float(i), alt_ref=rng.uniform(-50.0, 300.0), climb_ref=rng.uniform(-20.0, 20.0))
            d = s.check(0.01 * i, vs(t=0.01 * i, alt=alt), plan, LOST, known)
            assert d.plan.alt_ref <= bound + 1e-9 and d.speed_scale == 0.0
            assert -3.0 <= d.plan.climb_ref <= 5.0
            if alt > bound + 3.0:
                assert d.plan.climb_ref == -3.0  # above it: descend at the limit
            assert d.state in ("sensor_lost", "too_high", "terrain_failsafe")
        assert d.state == "too_high"  # 290 m > the 150 m ceiling above take-off: too high, not lost


def test_no_range_above_the_ceiling_is_too_high_and_descends_to_it():
    s = Safety(SafetyConfig(ceiling_m=150.0), 40.0, A45, 70.0)
    d = s.check(1.0, vs(t=1.0, alt=400.0), Plan(t=1.0, alt_ref=420.0, climb_ref=3.0), LOST, TerrainMap())
    assert d.state == "too_high" and d.action is None
    assert d.plan.alt_ref == 150.0 and d.plan.climb_ref == -3.0  # lost up there: the ceiling is the most
    assert "too high, descend to 150.0 m" in d.events[-1]
    for k in range(100):  # 10 s too high: no terrain failsafe (the sensor is not lost, it is out of reach)
        d = s.check(
            1.0 + 0.1 * k, vs(t=1.0 + 0.1 * k, alt=400.0), Plan(t=1.0, alt_ref=420.0), LOST, TerrainMap()
        )
    assert d.state == "too_high" and d.action is None


def test_absolute_ceiling_above_take_off_is_never_exceeded_by_the_plan():
    s = Safety(SafetyConfig(ceiling_m=150.0, ceiling_agl_m=120.0), 40.0, A45, 70.0)
    m = TerrainMap(behind_m=100.0)
    m.follow(100.0)
    for k in range(200):
        m.add_hit(90.0 + 0.1 * k, 100.0)  # a 100 m plateau below: 120 m above it is 220 m
    d = s.check(1.0, vs(t=1.0, alt=140.0), Plan(t=1.0, alt_ref=200.0, climb_ref=4.0), good_at(1.0), m)
    assert d.plan.alt_ref == 150.0 and d.plan.climb_ref == pytest.approx(4.0)
    assert "150 m above take-off" in d.events[0]
    d = s.check(1.1, vs(t=1.1, alt=160.0), Plan(t=1.1, alt_ref=200.0, climb_ref=4.0), good_at(1.1), m)
    assert d.plan.alt_ref == 150.0 and d.plan.climb_ref == -3.0


def test_stale_reading_counts_as_lost():
    s = Safety(SafetyConfig(sensor_timeout_s=1.0), 40.0, A45, 70.0)
    d = s.check(10.0, vs(t=10.0), Plan(t=10.0, alt_ref=40.0), good_at(8.5), ground())
    assert d.state == "sensor_lost" and "stale: last good reading 1.50 s ago" in d.events[0]


@pytest.mark.parametrize("action", ["hold", "land"])
def test_terrain_failsafe_after_5_s(action):
    s = Safety(SafetyConfig(terrain_failsafe_s=5.0, failsafe_action=action), 40.0, A45, 70.0)
    terrain = ground()
    states, actions, events = [], [], []
    for k in range(0, 61):
        t = 10.0 + 0.1 * k
        d = s.check(t, vs(t=t), Plan(t=t, alt_ref=40.0), LOST, terrain)
        states.append(d.state)
        actions.append(d.action)
        events.extend(d.events)
    assert states[49] == "sensor_lost" and actions[49] is None  # 4.9 s
    assert states[50] == "terrain_failsafe" and actions[50] == action  # 5.0 s
    assert all(a == action for a in actions[50:])
    assert len(events) == 2 and events[1].startswith("safety sensor_lost -> terrain_failsafe")
    assert action in events[1]
    d = s.check(17.0, vs(t=17.0), Plan(t=17.0, alt_ref=40.0), good_at(17.0), terrain)
    assert d.state == "nominal" and d.action is None
    assert d.events[0] == "rangefinder recovered after 7.0 s"


def test_ceiling_and_rate_limits():
    s = Safety(SafetyConfig(ceiling_agl_m=120.0, max_climb_mps=5.0, max_descent_mps=3.0), 40.0, A45, 70.0)
    terrain = ground()
    d = s.check(1.0, vs(t=1.0), Plan(t=1.0, alt_ref=200.0, climb_ref=12.0), good_at(1.0), terrain)
    assert d.plan.alt_ref == pytest.approx(120.0) and d.plan.climb_ref == pytest.approx(5.0)
    assert d.events[0].startswith("ceiling: alt_ref 200.0 m clamped to 120.0 m")
    d = s.check(1.1, vs(t=1.1), Plan(t=1.1, alt_ref=38.0, climb_ref=-10.0), good_at(1.1), terrain)
    assert d.plan.climb_ref == pytest.approx(-3.0) and d.plan.alt_ref == 38.0
    assert d.events == ("ceiling: no longer clamping",)


def test_start_check():
    assert Safety(SafetyConfig(), 40.0, A45, 70.0).start_check() == []  # 40 sqrt2 = 56.6 < 63
    problems = Safety(SafetyConfig(), 60.0, A45, 70.0).start_check()
    assert len(problems) == 1 and "84.9 m" in problems[0] and "70.0 m" in problems[0]
    assert any(
        "min_clearance" in p
        for p in Safety(SafetyConfig(min_clearance_m=50.0), 40.0, A45, 70.0).start_check()
    )
    assert any(
        "ceiling" in p for p in Safety(SafetyConfig(ceiling_agl_m=30.0), 40.0, A45, 70.0).start_check()
    )
    with pytest.raises(ValueError, match="failsafe_action"):
        SafetyConfig(failsafe_action="rtl")


def test_thrust_bounded_around_hover_so_a_held_target_builds_a_bounded_vertical_speed():
    from companion.messages import Command
    from companion.safety.authority import bound_thrust, thrust_bounds

    # the stall: about 60 N held on a 1 kg vehicle; bounded to hover + 3 m/s^2 at the pitch
    cmd = bound_thrust(Command(t=0.0, mode="attitude", thrust_n=60.0, pitch=-0.1), 1.0, 9.8, 3.0, 3.0)
    assert cmd.thrust_n == pytest.approx((9.8 + 3.0) / math.cos(0.1))
    az = cmd.thrust_n * math.cos(0.1) / 1.0 - 9.8
    assert az == pytest.approx(3.0)
    # held for ArduPilot's GUID_TIMEOUT (3 s): 9 m/s, 13.5 m -- not 126 m/s
    assert az * 3.0 == pytest.approx(9.0) and 0.5 * az * 3.0**2 == pytest.approx(13.5)
    lo, hi = thrust_bounds(1.0, 9.8, 0.0, 3.0, 3.0)
    assert (lo, hi) == pytest.approx((6.8, 12.8))
    low = bound_thrust(Command(t=0.0, mode="attitude", thrust_n=0.0, pitch=0.0), 1.0, 9.8, 3.0, 3.0)
    assert low.thrust_n == pytest.approx(6.8)  # a descent of at most 3 m/s^2, never free fall
    within = Command(t=0.0, mode="attitude", thrust_n=10.0, pitch=0.0)
    assert bound_thrust(within, 1.0, 9.8, 3.0, 3.0) is within


def test_freshness_gap_and_age_and_reengagement_after_fresh_data():
    from companion.safety.freshness import Freshness

    f = Freshness(stale_s=0.1, reengage_s=0.5)
    assert f.check(1.00, 0.0) is None and f.check(1.01, 0.0) is None  # 10 ms apart: fresh
    assert f.check(2.01, 0.0) == "no control cycle for 1.00 s (> 0.1 s)"  # a 1 s stall
    assert f.check(2.02, 0.25) == "newest state 0.25 s old (> 0.1 s)"  # delayed on the way
    for k in range(1, 50):
        assert f.check(2.02 + 0.01 * k, 0.0) is None
    assert f.fresh_for(2.51) == pytest.approx(0.48) and not f.may_reengage(2.51)
    f.check(2.53, 0.0)
    assert f.may_reengage(2.53)

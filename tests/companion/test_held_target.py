"""No single attitude target, held for the autopilot's timeout, may hurt the vehicle.

For every airframe preset at every accepted clearance (3-40 m), whatever the controller asks: the thrust
the pipeline sends, held for GUID_TIMEOUT / COM_OF_LOSS_T from the vehicle's vertical speed now and then
stopped at the autopilot's deceleration, loses at most the clearance margin (clearance - floor) and gains
at most the margin to the ceiling. The held flight is integrated here step by step, independently of
the closed form the pipeline uses.
"""

import math

import numpy as np
import pytest

from companion import config as C
from companion.airframe import list_airframes
from companion.messages import Command, CommandMode, VehicleState
from companion.pipeline import Pipeline
from companion.safety.authority import HANDOVER_S, bound_thrust, held_accel_floor, held_loss

CLEARANCES_M = (3.0, 5.0, 10.0, 20.0, 40.0)
HOLDS_S = (1.0, 3.0)  # PX4's COM_OF_LOSS_T, ArduPilot's GUID_TIMEOUT defaults


def held_extremes(vz: float, accel: float, hold_s: float, decel: float, dt: float = 1e-3) -> tuple:
    """(lowest, highest) altitude relative to now: ``accel`` held ``hold_s``, then the autopilot stops the
    vertical motion at ``decel`` -- integrated in ``dt`` steps (semi-implicit Euler), not the closed form."""
    v = vz + accel * dt * np.arange(1, round(hold_s / dt) + 1)
    v1 = float(v[-1])
    n_stop = math.ceil(abs(v1) / (decel * dt))
    stop = v1 - math.copysign(decel * dt, v1) * np.arange(1, n_stop + 1)
    stop = np.where(np.sign(stop) == np.sign(v1), stop, 0.0)
    z = np.cumsum(np.concatenate([v, stop])) * dt
    return min(0.0, float(z.min())), max(0.0, float(z.max()))


def pipeline_over_flat_ground(airframe: str, clearance_m: float) -> Pipeline:
    cfg = C.load_config(None, {"vehicle": {"airframe": airframe}, "mission": {"clearance_m": clearance_m}})
    p = Pipeline(cfg)
    p.terrain.follow(0.0)
    for k in range(-100, 1500):
        p.terrain.add_hit(0.1 * k, 0.0)
    return p


@pytest.mark.parametrize("hold_s", HOLDS_S)
@pytest.mark.parametrize("clearance_m", CLEARANCES_M)
@pytest.mark.parametrize("airframe", list_airframes())
def test_a_held_target_never_loses_more_than_the_clearance_margin(airframe, clearance_m, hold_s):
    p = pipeline_over_flat_ground(airframe, clearance_m)
    p.hold_s = hold_s
    v, s = p.vehicle, p.safety.cfg
    margin = clearance_m - s.min_clearance_m
    decel = s.hold_decel_mps2
    for t in (0.0, 0.3 * HANDOVER_S, 2.0 * HANDOVER_S):  # through the hand-over ramp and after it
        for vz in np.linspace(-s.max_descent_mps, s.max_climb_mps, 9):
            for pitch in (-v.max_pitch_rad, 0.0, v.max_pitch_rad):
                vs = VehicleState(t=t, x=0.0, alt=clearance_m, vx=10.0, vz_up=float(vz), pitch=pitch)
                for thrust in (v.thrust_min_n, v.thrust_max_n):  # the controller asks for everything
                    asked = Command(t=t, mode=CommandMode.ATTITUDE, thrust_n=thrust, pitch=pitch)
                    cmd = bound_thrust(asked, v.mass_kg, v.g, *p.held_band(t, vs, pitch))
                    accel = cmd.thrust_n * math.cos(pitch) / v.mass_kg - v.g
                    lo, hi = held_extremes(float(vz), accel, hold_s, decel)
                    assert -lo <= margin + 0.01, (vz, pitch, thrust, accel, lo, margin)
                    assert hi <= s.ceiling_m - clearance_m + 0.01, (vz, pitch, thrust, accel, hi)
                    # within the airframe's band around hover (the closed form agrees with the integration)
                    assert -s.max_accel_down_mps2 - 1e-9 <= accel <= s.max_accel_up_mps2 + 1e-9
                    assert held_loss(float(vz), accel, hold_s, decel) == pytest.approx(-lo, abs=0.02)
    # not a hover lock: level at the clearance, the descent authority is all the margin (or the band) allows
    level = VehicleState(t=9.0, x=0.0, alt=clearance_m, vx=10.0, vz_up=0.0)
    down = p.held_band(9.0, level, 0.0)[1]
    assert down == pytest.approx(min(s.max_accel_down_mps2, -held_accel_floor(0.0, margin, hold_s, decel)))
    assert down > 0.1


def test_the_floor_is_the_exact_inverse_of_the_loss():
    for vz in (-3.0, -0.5, 0.0, 2.2):
        for margin in (0.5, 2.25, 30.0):
            a = held_accel_floor(vz, margin, 3.0, 1.0)
            assert held_loss(vz, a, 3.0, 1.0) == pytest.approx(margin, abs=1e-9)
            assert held_loss(vz, a + 0.05, 3.0, 1.0) < margin < held_loss(vz, a - 0.05, 3.0, 1.0)
    # the hand-over: climbing 2.2 m/s at 40 m (margin 30 m), ArduPilot's 3 s, WPNAV_ACCEL_Z 1 m/s^2:
    # hover - 3.00 m/s^2 at most; 3 m/s^2 held builds -6.8 m/s, 6.9 m lower, and the stop takes 23.1 m more
    assert held_accel_floor(2.2, 30.0, 3.0, 1.0) == pytest.approx(-3.00, abs=0.005)
    assert held_loss(2.2, -3.0, 3.0, 1.0) == pytest.approx(6.9 + 6.8**2 / 2.0)
    assert held_accel_floor(-1.0, 0.0, 3.0, 1.0) == math.inf  # at the floor and descending: climb


def test_the_first_target_after_an_engagement_is_hover_and_the_band_opens_over_the_hand_over():
    p = pipeline_over_flat_ground("thesis", 40.0)  # 6 m/s^2 band, floor 10 m, ceiling 120 m above ground
    vs = VehicleState(t=0.0, x=0.0, alt=40.0, vx=10.0, vz_up=0.0)
    assert p.held_band(10.0, vs, 0.2) == (0.0, 0.0)  # the first cycle: hover at the pitch
    assert p.held_band(10.0 + 0.25 * HANDOVER_S, vs, 0.2) == pytest.approx((1.5, 1.5))  # a quarter of it
    up, down = p.held_band(10.0 + 2.0 * HANDOVER_S, vs, 0.2)
    # then what a 3 s hold allows: 30 m down to the floor (2.13 m/s^2), 80 m up to the ceiling (3.74)
    assert down == pytest.approx(-held_accel_floor(0.0, 30.0, 3.0, 1.0)) and down == pytest.approx(
        2.13, abs=0.01
    )
    assert up == pytest.approx(-held_accel_floor(0.0, 80.0, 3.0, 1.0)) and up == pytest.approx(3.75, abs=0.01)
    p.reset()  # a re-engagement ramps again
    assert p.held_band(20.0, vs, 0.2) == (0.0, 0.0)
    # descending fast at 12 m (2 m above the floor): even the first target must stop the descent itself
    low = VehicleState(t=0.0, x=0.0, alt=12.0, vx=10.0, vz_up=-3.0)
    p.reset()
    up, down = p.held_band(30.0, low, 0.0)
    assert up == -down == pytest.approx(3.0**2 / (2.0 * 2.0))  # stops within the 2 m left: 2.25 m/s^2 up

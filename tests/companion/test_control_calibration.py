"""Thrust-model calibration: the autopilot's hover throttle, tilt and climb limits over the airframe file's,
what was missing said so; the SITL flavors serve the parameters; hover measured in flight as the fallback."""

import dataclasses
import math

import pytest

from companion.control import CONTROLLERS, VehicleParams
from companion.control.calibration import HoverEstimator, calibrate, param_names
from companion.messages import Plan, VehicleState
from sitl.autopilot.core import Autopilot, AutopilotConfig
from sitl.autopilot.flavors import FLAVORS
from sitl.dynamics import load_preset


def sitl_params(flavor: str, preset: str) -> dict:
    ap = Autopilot(FLAVORS[flavor], load_preset(preset), AutopilotConfig())
    return {n: ap.params[n] for n in param_names(flavor) if n in ap.params}


@pytest.mark.parametrize("preset", ["thesis", "realistic", "hexa_spray", "quad_fast"])
@pytest.mark.parametrize("flavor", ["ardupilot", "px4"])
def test_the_sitl_reports_what_the_preset_is_and_calibration_gives_the_file_back(flavor, preset):
    params = sitl_params(flavor, preset)
    assert set(params) == set(param_names(flavor))  # every parameter is served
    v = VehicleParams.load(preset)
    cal = calibrate(v, params, flavor)
    assert cal.vehicle.thrust_max_n == pytest.approx(v.thrust_max_n, rel=1e-9)
    assert cal.vehicle.max_pitch_rad == pytest.approx(v.max_pitch_rad, abs=1e-4)  # ANGLE_MAX is in cdeg
    assert set(cal.read) == set(param_names(flavor))
    # the autopilot's climb limits cap the airframe's comfort limits: ArduCopter 4.7's PILOT_SPEED_UP 250
    # cm/s with PILOT_SPEED_DN 0 (= PILOT_SPEED_UP), PX4 1.17's MPC_Z_VEL_MAX_UP 3 / _DN 1.5 m/s
    up, dn = (2.5, 2.5) if flavor == "ardupilot" else (3.0, 1.5)
    assert cal.vehicle.max_climb_mps == min(v.max_climb_mps, up)
    assert cal.vehicle.max_descent_mps == min(v.max_descent_mps, dn)


def test_a_real_arducopter_hover_throttle_sets_the_thrust_scale():
    # ArduCopter 4.7 SITL: MOT_THST_HOVER 0.36 -- the thesis model's "36 N" was really 36 % throttle
    v = VehicleParams.load("thesis")
    cal = calibrate(v, {"MOT_THST_HOVER": 0.36, "ANGLE_MAX": 3000, "PILOT_SPEED_UP": 250}, "ardupilot")
    assert cal.vehicle.thrust_max_n == pytest.approx(9.8 / 0.36)
    assert cal.vehicle.thrust_max_n * 0.36 == pytest.approx(v.mass_kg * v.g)  # hover at its hover throttle
    assert cal.vehicle.max_pitch_rad == 0.2  # the thesis file's 0.2 rad is tighter than 30 deg
    assert cal.vehicle.max_climb_mps == 2.5
    # PILOT_SPEED_DN missing: the airframe's, and the notes say so
    assert cal.vehicle.max_descent_mps == v.max_descent_mps
    assert "max_descent_mps 3 m/s from the airframe thesis (PILOT_SPEED_DN not reported)" in cal.notes
    assert "thrust_max_n 27.2 N from MOT_THST_HOVER 0.360 (airframe thesis: 100.0 N)" in cal.notes
    # ArduCopter's PILOT_SPEED_DN 0 means "as PILOT_SPEED_UP"
    cal0 = calibrate(v, {"PILOT_SPEED_UP": 200, "PILOT_SPEED_DN": 0}, "ardupilot")
    assert cal0.vehicle.max_descent_mps == 2.0


def test_nothing_readable_keeps_the_file_and_says_each_number():
    v = VehicleParams.load("realistic")
    cal = calibrate(v, {}, "px4")
    assert cal.vehicle == v and cal.read == ()
    assert len(cal.notes) == 4 and all("from the airframe realistic" in n for n in cal.notes)
    assert "no MPC_THR_HOVER, no hover measured" in cal.notes[0]


def test_an_implausible_hover_is_refused_and_the_measured_one_used():
    v = VehicleParams.load("realistic")
    cal = calibrate(v, {"MPC_THR_HOVER": 0.0}, "px4", measured_hover=0.42)
    assert cal.vehicle.thrust_max_n == pytest.approx(1.5 * 9.81 / 0.42)
    assert cal.notes[0] == "MPC_THR_HOVER 0 outside [0.05, 0.9], not used"
    assert cal.notes[1].startswith("thrust_max_n 35.0 N from hover measured in flight 0.420")
    with pytest.raises(ValueError, match="flavor"):
        calibrate(v, {}, "inav")


def test_hover_measured_in_the_first_seconds_of_a_closed_loop_with_a_wrong_model():
    """The companion believes the thesis's 100 N; the vehicle (1 kg) really has 35 N at full throttle. The
    PID's integral finds the throttle that holds the altitude; the estimator reads it: hover = 9.8 / 35."""
    dt, true_max = 0.01, 35.0
    believed = VehicleParams.load("thesis")
    ctl = CONTROLLERS.create("pid", vehicle=believed, dt=dt)
    est = HoverEstimator()
    alt, vz, hover = 40.0, 0.0, None
    plan = Plan(t=0.0, alt_ref=40.0, speed_ref=0.0)
    for k in range(2000):
        t = k * dt
        cmd = ctl.update(t, VehicleState(t=t, x=0.0, alt=alt, vx=0.0, vz_up=vz), plan)
        throttle = cmd.thrust_n / believed.thrust_max_n  # what SET_ATTITUDE_TARGET carries
        hover = est.update(t, throttle, 0.0, vz)
        az = throttle * true_max / 1.0 - 9.8
        vz += az * dt
        alt += vz * dt
    assert hover == pytest.approx(9.8 / true_max, rel=0.02)
    cal = calibrate(believed, {}, "ardupilot", measured_hover=hover)
    assert cal.vehicle.thrust_max_n == pytest.approx(true_max, rel=0.02)


def test_hover_estimator_reads_the_hover_from_the_throttle_and_the_vertical_acceleration():
    """Each 1 s window gives g mean(u) / (g + dvz/dt): level flight at u 0.4 is hover 0.4; u 0.44 while
    accelerating up at 0.981 m/s^2 is 9.81 x 0.44 / 10.791 = 0.4 too. The first 2 s, a tilt beyond 0.7 rad,
    a throttle at 0 or 1 (a clamped command), over 1 m/s of climb or 1 m/s^2 say nothing."""
    g = 9.81
    est = HoverEstimator(g=g)
    t, vz = 0.0, 0.0

    def fly(n, u, tilt=0.0, a=0.0, vertical=True):
        nonlocal t, vz
        for _ in range(n):
            est.update(t, u, tilt, vz, vertical)
            t, vz = t + 0.01, vz + a * 0.01

    fly(200, 0.9)  # settling
    fly(300, 0.5, tilt=0.8)  # tilted beyond 0.7 rad
    fly(300, 1.0)  # clamped
    assert est.hover is None
    fly(350, 0.4)  # level flight
    assert est.hover == pytest.approx(0.4, rel=1e-9)
    fly(100, 0.44, a=0.1 * g)  # accelerating up at 0.98 m/s^2 for 1 s: the same hover
    assert est.hover == pytest.approx(0.4, rel=1e-9)
    fly(200, 0.5, a=1.5)  # faster than 1 m/s up, accelerating at 1.5 m/s^2: ignored
    assert est.hover == pytest.approx(0.4, rel=1e-9)
    # the body thrust (PX4): its vertical part u cos(tilt) holds the weight
    est2 = HoverEstimator(g=g, settle_s=0.0)
    for k in range(400):
        est2.update(k * 0.01, 0.5, 0.3, 0.8, vertical=False)
    assert est2.hover == pytest.approx(0.5 * math.cos(0.3), rel=1e-9)
    est2.reset()
    assert est2.hover is None and dataclasses.is_dataclass(VehicleParams)


def test_the_hover_learnt_in_flight_replaces_the_parameter_and_says_so():
    v = VehicleParams.load("realistic")
    cal = calibrate(v, {"MOT_THST_HOVER": 0.39}, "ardupilot", measured_hover=0.36)
    assert cal.vehicle.thrust_max_n == pytest.approx(1.5 * 9.81 / 0.36)
    assert "MOT_THST_HOVER 0.39 read; the hover learnt in flight replaces it" in cal.notes


@pytest.mark.parametrize(
    ("params", "vertical", "note"),
    [
        ({"ATC_ANGLE_BOOST": 1}, True, "vertical thrust (ATC_ANGLE_BOOST 1)"),
        ({"ATC_ANGLE_BOOST": 0}, False, "body thrust (ATC_ANGLE_BOOST 0)"),
        ({}, True, "vertical thrust (ATC_ANGLE_BOOST not reported: ArduCopter's default 1)"),
    ],
)
def test_arducopters_angle_boost_makes_the_thrust_vertical(params, vertical, note):
    cal = calibrate(VehicleParams.load("realistic"), params, "ardupilot")
    assert cal.vertical_throttle is vertical
    assert f"attitude thrust sent as {note}" in cal.notes
    assert calibrate(VehicleParams.load("realistic"), {}, "px4").vertical_throttle is False


def test_with_no_airframe_given_the_autopilots_limits_are_the_vehicles():
    """`auto` (the default): PX4's MPC_TILTMAX_AIR 45 deg and MPC_Z_VEL_MAX_UP 3 m/s are taken as they are,
    looser than the realistic file's 35 deg or not; the same numbers on `--airframe realistic` only cap."""
    px4 = {"MPC_THR_HOVER": 0.5, "MPC_TILTMAX_AIR": 45.0, "MPC_Z_VEL_MAX_UP": 5.0, "MPC_Z_VEL_MAX_DN": 1.0}
    auto = calibrate(VehicleParams.load("auto"), px4, "px4").vehicle
    assert auto.max_pitch_rad == pytest.approx(math.radians(45.0), rel=1e-12)
    assert (auto.max_climb_mps, auto.max_descent_mps) == (5.0, 1.0)
    real = calibrate(VehicleParams.load("realistic"), px4, "px4").vehicle
    assert real.max_pitch_rad == pytest.approx(0.6108652382) and real.max_climb_mps == 4.0
    assert real.max_descent_mps == 1.0  # tighter: capped
    note = calibrate(VehicleParams.load("auto"), px4, "px4").notes
    assert any("MPC_TILTMAX_AIR 45 (no airframe given: the autopilot's)" in n for n in note)

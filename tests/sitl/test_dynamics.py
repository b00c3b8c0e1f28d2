"""Dynamics: presets, planar and 6-DOF models against closed-form physics."""

import math
from dataclasses import replace

import numpy as np
import pytest

from sitl.dynamics import (
    FullModel,
    PlanarModel,
    PresetError,
    WindConfig,
    full_derivative,
    list_presets,
    load_preset,
    make_model,
    mix,
    planar_derivative,
    wrench,
)

THESIS = load_preset("thesis")
DT = 0.0025


def run(model, seconds, thrust, tau_roll=0.0, tau_pitch=0.0, tau_yaw=0.0, dt=DT):
    for _ in range(int(round(seconds / dt))):
        model.step(dt, thrust, tau_roll, tau_pitch, tau_yaw)
    return model.truth


# --- presets ---------------------------------------------------------------------------------------------


def test_bundled_presets_and_thesis_values():
    assert list_presets() == ["hexa_spray", "quad_fast", "realistic", "thesis", "thesis_table31"]
    p = THESIS
    assert (p.mass_kg, p.ixx, p.iyy, p.izz, p.g) == (1.0, 0.002, 0.002, 0.01, 9.8)
    assert (p.thrust_min_n, p.thrust_max_n, p.torque_max_nm, p.physics_dt_s) == (0.0, 100.0, 5.0, 0.0025)
    t31 = load_preset("thesis_table31")
    assert (t31.mass_kg, t31.ixx, t31.iyy, t31.izz) == (1.2, 0.002, 0.002, 0.005)


@pytest.mark.parametrize("name", ["thesis", "thesis_table31", "realistic"])
def test_preset_max_thrust_is_reachable_by_the_rotors(name):
    p = load_preset(name)
    assert 4 * p.rotor_thrust_max_n >= p.thrust_max_n * (1 - 1e-9)


def test_realistic_preset():
    p = load_preset("realistic")
    assert p.mass_kg == 1.5
    assert p.thrust_max_n / (p.mass_kg * p.g) == pytest.approx(2.0, abs=1e-3)
    assert math.degrees(p.tilt_max_rad) == pytest.approx(35.0, abs=1e-6)
    assert p.motor_tau_s == 0.05 and p.linear_drag_n_per_mps > 0


def test_preset_by_path_and_errors_name_key_and_file(tmp_path):
    text = (load_preset.__globals__["PRESET_DIR"] / "thesis.toml").read_text()
    good = tmp_path / "mine.toml"
    good.write_text(text.replace("mass_kg = 1.0", "mass_kg = 2.0"))
    p = load_preset(str(good))
    assert p.name == "mine" and p.mass_kg == 2.0
    bad = tmp_path / "bad.toml"
    bad.write_text(text + "\nmass_lb = 3\n")
    with pytest.raises(PresetError, match=r"bad\.toml.*unknown key 'mass_lb'"):
        load_preset(str(bad))
    missing = tmp_path / "missing.toml"
    missing.write_text("\n".join(ln for ln in text.splitlines() if not ln.startswith("iyy")))
    with pytest.raises(PresetError, match=r"missing\.toml.*missing key 'iyy'"):
        load_preset(str(missing))
    with pytest.raises(PresetError, match="unknown preset 'nope'"):
        load_preset("nope")


# --- planar model ----------------------------------------------------------------------------------------


def test_planar_hover_holds_altitude_exactly_for_10_s():
    m = make_model("planar", THESIS, x=3.0, alt=40.0)
    tr = run(m, 10.0, THESIS.mass_kg * THESIS.g)
    assert tr.alt == 40.0 and tr.vz_up == 0.0 and tr.x == 3.0
    assert tr.thrust_n == pytest.approx(9.8)


@pytest.mark.parametrize("kind", ["planar", "full"])
def test_free_fall_matches_g_t2_over_2(kind):
    m = make_model(kind, THESIS, alt=100.0)
    tr = run(m, 2.0, 0.0)
    expected = 100.0 - 0.5 * 9.8 * 2.0**2
    assert tr.alt == pytest.approx(expected, rel=1e-9)
    assert tr.vz_up == pytest.approx(-9.8 * 2.0, rel=1e-9)
    assert tr.thrust_n == 0.0


def test_planar_forward_acceleration_sign():
    th = -0.1  # nose down
    u = THESIS.mass_kg * THESIS.g / math.cos(th)
    d = planar_derivative((0.0, 40.0, th, 0.0, 0.0, 0.0, u, 0.0), (u, 0.0, 0.0, 0.0), THESIS)
    assert d[3] == pytest.approx(9.8 * math.tan(0.1), rel=1e-12)
    assert d[4] == pytest.approx(0.0, abs=1e-12)
    m = PlanarModel(THESIS, alt=40.0)
    m.state = (0.0, 40.0, th, 0.0, 0.0, 0.0, 0.0, 0.0)
    tr = run(m, 1.0, u)
    assert tr.x == pytest.approx(0.5 * 9.8 * math.tan(0.1), rel=1e-9)
    assert tr.alt == pytest.approx(40.0, abs=1e-9)


def test_constant_torque_pitch_is_integrated_exactly():
    m = make_model("planar", THESIS, alt=40.0)
    tr = run(m, 0.1, 9.8, tau_pitch=0.001)  # theta = tau/(2 Iyy) t^2
    assert tr.pitch == pytest.approx(0.001 / 0.002 / 2 * 0.1**2, rel=1e-9)
    assert tr.pitch_rate == pytest.approx(0.001 / 0.002 * 0.1, rel=1e-9)


def _drag_decay_error(dt):
    p = replace(THESIS, linear_drag_n_per_mps=3.0)  # k/m = 3 1/s
    m = PlanarModel(p, alt=10.0)
    m.state = (0.0, 10.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0)
    tr = run(m, 1.0, p.mass_kg * p.g, dt=dt)
    exact = 10.0 + 5.0 / 3.0 * (1.0 - math.exp(-3.0))
    return abs(tr.alt - exact)


def test_rk4_error_is_fourth_order():
    e1, e2 = _drag_decay_error(0.05), _drag_decay_error(0.025)
    assert e1 > 1e-9
    assert 14.0 < e1 / e2 < 18.0


def test_thrust_and_torque_clamping():
    m = make_model("planar", THESIS, alt=40.0)
    m.step(DT, -5.0, 0.0, 0.0, 0.0)
    assert m.truth.thrust_n == 0.0
    m.step(DT, 150.0, 0.0, 0.0, 0.0)
    assert m.truth.thrust_n == 100.0
    m = make_model("planar", THESIS, alt=40.0)
    m.step(DT, 9.8, 0.0, 50.0, 0.0)  # clamped to 5 N m -> q = 5/0.002 dt
    assert m.truth.pitch_rate == pytest.approx(5.0 / 0.002 * DT, rel=1e-12)


def test_motor_lag_first_order_response():
    p = load_preset("realistic")
    m = make_model("planar", p, alt=40.0)
    tr = run(m, p.motor_tau_s, 20.0)
    assert tr.thrust_n == pytest.approx(20.0 * (1.0 - math.exp(-1.0)), rel=1e-6)


def test_ground_contact_puts_vehicle_at_rest():
    m = make_model("planar", THESIS, alt=10.0)
    run(m, 1.0, 0.0, tau_pitch=0.01)
    m.set_ground(2.5)
    tr = m.truth
    assert (tr.alt, tr.vx, tr.vz_up, tr.pitch, tr.pitch_rate) == (2.5, 0.0, 0.0, 0.0, 0.0)


def test_bad_kind_and_non_finite_command():
    with pytest.raises(ValueError, match="unknown dynamics model 'quad'"):
        make_model("quad", THESIS)
    with pytest.raises(ValueError, match="non-finite"):
        make_model("planar", THESIS).step(DT, math.nan, 0, 0, 0)


# --- full model -------------------------------------------------------------------------------------------


def test_mixer_round_trip_and_rotor_layout():
    rng = np.random.default_rng(1)
    for _ in range(50):
        cmd = (rng.uniform(0, 100), *rng.uniform(-2, 2, 3))
        np.testing.assert_allclose(wrench(mix(*cmd, THESIS), THESIS), cmd, rtol=1e-12, atol=1e-12)
    w1, w2, w3, w4 = mix(9.8, 0.0, 0.5, 0.0, THESIS)  # nose up: front (1) faster than rear (3)
    assert w1 > w3 and w2 == w4
    w1, w2, w3, w4 = mix(9.8, 0.5, 0.0, 0.0, THESIS)  # roll right: left (4) faster than right (2)
    assert w4 > w2 and w1 == w3


def test_full_hover_and_rotor_speed():
    m = make_model("full", THESIS, alt=40.0)
    tr = run(m, 10.0, 9.8)
    assert (tr.alt, tr.vz_up, tr.roll, tr.pitch, tr.yaw) == (40.0, 0.0, 0.0, 0.0, 0.0)
    assert m.state[12:] == pytest.approx((9.8 / 4 / 2.5e-5,) * 4, rel=1e-12)


def test_full_rotor_saturation_reports_the_applied_wrench():
    m = make_model("full", THESIS, alt=40.0)
    m.step(DT, 100.0, 0.0, 5.0, 0.0)
    # w1 = 1.4e6 clamps to 1e6 rad^2/s^2: U = b (1e6 + 1e6 + 6e5 + 1e6) = 90 N, tau = L b 4e5 = 2.5 N m
    assert m.truth.thrust_n == pytest.approx(90.0, rel=1e-12)
    assert m.applied_wrench[2] == pytest.approx(2.5, rel=1e-12)


def test_full_matches_planar_for_pitch_only_flight():
    pm, fm = make_model("planar", THESIS, alt=40.0), make_model("full", THESIS, alt=40.0)
    for k in range(400):
        tau = 0.002 * math.sin(0.05 * k)
        pm.step(DT, 10.0, 0.0, tau, 0.0)
        fm.step(DT, 10.0, 0.0, tau, 0.0)
    a, b = pm.truth, fm.truth
    for f in ("x", "alt", "vx", "vz_up", "pitch", "pitch_rate", "thrust_n"):
        assert getattr(b, f) == pytest.approx(getattr(a, f), rel=1e-9, abs=1e-12), f
    assert b.y == 0.0 and b.roll == 0.0 and b.yaw == 0.0


def test_full_roll_and_yaw_signs():
    g, u = 9.8, 9.8 / math.cos(0.1)
    s = [0.0] * 16
    s[6] = 0.1  # roll right wing down -> accelerate east
    s[12:] = [u / 4 / 2.5e-5] * 4
    d = full_derivative(tuple(s), (*s[12:], 0.0, 0.0, 0.0), THESIS)
    assert d[4] == pytest.approx(g * math.tan(0.1), rel=1e-12) and d[3] == pytest.approx(0.0, abs=1e-12)
    s[6], s[7], s[8] = 0.0, -0.1, math.pi / 2  # nose down while facing east -> accelerate east
    d = full_derivative(tuple(s), (*s[12:], 0.0, 0.0, 0.0), THESIS)
    assert d[4] == pytest.approx(g * math.tan(0.1), rel=1e-12) and d[3] == pytest.approx(0.0, abs=1e-12)
    m = make_model("full", THESIS, alt=40.0)
    m.step(DT, 9.8, 0.0, 0.0, 0.01)  # yaw torque -> yaw rate tau/Izz dt
    assert m.truth.yaw_rate == pytest.approx(0.01 / 0.01 * DT, rel=1e-9)


def test_full_motor_lag_and_ground():
    p = load_preset("realistic")
    m = FullModel(p, alt=5.0)
    tr = run(m, p.motor_tau_s, 20.0)
    assert tr.thrust_n == pytest.approx(20.0 * (1.0 - math.exp(-1.0)), rel=1e-6)
    m.set_ground(1.0)
    assert (m.truth.alt, m.truth.vz_up) == (1.0, 0.0) and m.truth.thrust_n > 0


def test_wind_drags_the_vehicle_to_the_wind_speed_and_is_seeded():
    p = load_preset("realistic")
    m = make_model("planar", p, alt=40.0, wind=WindConfig(mean_x_mps=5.0))
    run(m, 30.0, p.mass_kg * p.g)  # time constant m/k = 5 s
    assert m.truth.vx == pytest.approx(5.0 * (1 - math.exp(-6.0)), rel=1e-6)

    def gusty(seed):
        fm = make_model("full", p, alt=40.0, wind=WindConfig(gust_sigma_mps=2.0, seed=seed))
        return run(fm, 2.0, p.mass_kg * p.g)

    assert gusty(3) == gusty(3)
    assert gusty(3).vx != gusty(4).vx


@pytest.mark.parametrize("name", ["thesis", "realistic"])
def test_unrolled_planar_step_equals_generic_rk4_of_the_derivative(name):
    from sitl.dynamics import rk4
    from sitl.dynamics.planar import planar_rk4_step

    p = load_preset(name)
    s = (1.0, 40.0, 0.1, 3.0, -1.0, 0.2, 12.0, 0.05)
    u = (20.0, -0.3, 1.0, 0.5)
    np.testing.assert_allclose(
        planar_rk4_step(s, u, p, 0.01), rk4(planar_derivative, s, u, p, 0.01), atol=1e-14
    )


# --- airframes shared with the companion, cruise trim, the inner attitude loop ------------------------------


@pytest.mark.parametrize("name", ["thesis", "realistic", "hexa_spray", "quad_fast"])
def test_the_sitl_and_the_companion_read_the_same_airframe(name):
    from companion.airframe import load_airframe

    p, a = load_preset(name), load_airframe(name)
    for key in ("mass_kg", "g", "thrust_min_n", "thrust_max_n", "tilt_max_rad", "iyy", "motor_tau_s"):
        assert getattr(p, key) == getattr(a, key), key
    assert a.linear_drag_n_per_mps == p.linear_drag_n_per_mps
    assert a.max_descent_mps < a.max_climb_mps and a.max_accel_mps2 < a.g * math.tan(a.tilt_max_rad)


@pytest.mark.parametrize(("name", "tw"), [("realistic", 2.0), ("hexa_spray", 1.6), ("quad_fast", 4.0)])
def test_new_presets_are_what_they_say(name, tw):
    p = load_preset(name)
    assert p.thrust_max_n / (p.mass_kg * p.g) == pytest.approx(tw)
    assert 4 * p.rotor_thrust_max_n == pytest.approx(p.thrust_max_n, rel=1e-4)
    assert p.linear_drag_n_per_mps > 0 and p.motor_tau_s > 0


@pytest.mark.parametrize("kind", ["planar", "full"])
@pytest.mark.parametrize("name", ["thesis", "realistic", "hexa_spray", "quad_fast"])
def test_cruise_trim_is_an_equilibrium_against_the_drag(kind, name):
    p = load_preset(name)
    m = make_model(kind, p, alt=40.0)
    m.trim(40.0, 10.0)
    pitch, thrust = p.cruise_trim(10.0)
    tr = run(m, 2.0, thrust, dt=p.physics_dt_s)
    assert tr.vx == pytest.approx(10.0, abs=1e-6) and tr.alt == pytest.approx(40.0, abs=1e-6)
    assert tr.pitch == pytest.approx(pitch, abs=1e-9)
    # drag k vx balanced by the thrust's forward part: tan(-pitch) = k vx / (m g)
    assert math.tan(-pitch) == pytest.approx(p.linear_drag_n_per_mps * 10.0 / (p.mass_kg * p.g))
    if p.linear_drag_n_per_mps == 0.0:
        assert (pitch, thrust) == (0.0, p.mass_kg * p.g)  # the thesis start, bit for bit


@pytest.mark.parametrize("name", ["thesis", "realistic", "hexa_spray", "quad_fast"])
def test_the_autopilots_attitude_loop_reaches_the_tilt_limit_whatever_the_torque_limit(name):
    """The derivative-only attitude law (B.4, Kd scaled with Iyy) answers a step once: on the realistic
    airframe the 0.61 rad step asked 30 N m of a 1 N m limit, and the vehicle stayed at 0.04 rad -- it
    crawled at ~1 m/s whatever was commanded. The impulse the limit cuts off is now delivered later."""
    from sitl.autopilot.control import AttitudeController

    p = load_preset(name)
    ctl = AttitudeController(p.iyy, p.torque_max_nm)
    model = make_model("planar", p, alt=40.0)
    model.trim(40.0, 0.0)
    ctl.update(p.physics_dt_s, 0.0, 0.0)  # level and flying: then the step
    cmd = -p.tilt_max_rad
    for _ in range(int(1.5 / p.physics_dt_s)):
        tr = model.truth
        model.step(p.physics_dt_s, p.mass_kg * p.g, tau_pitch=ctl.update(p.physics_dt_s, cmd, tr.pitch))
    assert model.truth.pitch == pytest.approx(cmd, abs=0.03 * abs(cmd))

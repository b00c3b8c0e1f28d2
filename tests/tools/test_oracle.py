"""The offline optimum: exact on flat terrain, below a causal PID on a step, limits and dynamics hold."""

from types import SimpleNamespace

import numpy as np
import pytest

from tools.oracle import dynamics_residual, oracle

THESIS = SimpleNamespace(name="thesis", mass_kg=1.0, g=9.8, thrust_min_n=0.0, thrust_max_n=100.0)
DT = 0.01


class _Profile:
    """Thesis-shaped terrains (B.1: 50 m flat lead-in): flat, and a 5 m x 30 m step."""

    def __init__(self, name, fn):
        self.name, self._fn = name, fn

    def heights(self, xs):
        return self._fn(np.asarray(xs, dtype=float))


FLAT = _Profile("flat", lambda x: np.zeros_like(x))
STEP = _Profile("step", lambda x: np.where((x >= 50.0) & (x <= 80.0), 5.0, 0.0))


def _reactive_pid_rms(terrain, preset, clearance=40.0, speed=10.0, distance=110.0):
    """Causal reference: the thesis altitude PID (B.2: Kp 13.8, Ki 8.27, Kd 6.07, + m g) following
    h(x) + c* directly below, on the same ZOH double integrator, thrust clamped to the limits."""
    n = int(round(distance / speed / DT))
    x = speed * DT * np.arange(n + 1)
    ref = terrain.heights(x) + clearance
    alt, vz, e_old, e_int = ref[0], 0.0, 0.0, 0.0
    errs = []
    for k in range(n + 1):
        errs.append(alt - ref[k])
        e = ref[k] - alt
        e_int += (e + e_old) * DT / 2
        u = 13.8 * e + 6.07 * (e - e_old) / DT + 8.27 * e_int + preset.mass_kg * preset.g
        e_old = e
        u = min(max(u, preset.thrust_min_n), preset.thrust_max_n)
        a = u / preset.mass_kg - preset.g
        alt, vz = alt + DT * vz + 0.5 * DT * DT * a, vz + DT * a
    return float(np.sqrt(np.mean(np.square(errs))))


def test_flat_terrain_is_followed_exactly():
    r = oracle(FLAT, THESIS)
    assert r.rms_err < 1e-3
    assert r.max_err < 1e-3
    np.testing.assert_allclose(r.thrust, 9.8, atol=1e-3)  # hover: U = m g


def test_step_oracle_beats_a_causal_pid():
    r = oracle(STEP, THESIS)
    pid = _reactive_pid_rms(STEP, THESIS)
    assert r.rms_err > 0.1  # a 5 m vertical face cannot be followed without error
    assert r.rms_err < pid
    # the face itself forces |e| >= half the step on one side of it
    assert r.max_err == pytest.approx(2.5, abs=0.1)
    assert r.min_clear > 37.0


def test_oracle_anticipates_the_step():
    r = oracle(STEP, THESIS)
    before = (r.x > 45.0) & (r.x < 50.0)
    assert np.max(r.alt[before]) > 40.5  # climbs before the face: only possible with look-ahead


@pytest.mark.parametrize("du_max", [None, 3.0])
def test_thrust_limits_hold_on_every_step(du_max):
    r = oracle(STEP, THESIS, du_max=du_max)
    assert np.all(r.thrust >= THESIS.thrust_min_n - 1e-9)
    assert np.all(r.thrust <= THESIS.thrust_max_n + 1e-9)
    assert r.sat_frac > 0.0  # descending off the step, the best is free fall (U = 0)
    if du_max is not None:
        du = np.diff(np.r_[THESIS.mass_kg * THESIS.g, r.thrust[:-1]])
        assert np.max(np.abs(du)) <= du_max + 1e-5


def test_rate_limit_and_limits_cost_accuracy():
    free = oracle(STEP, THESIS, thrust_limits=False)
    lim = oracle(STEP, THESIS)
    rate = oracle(STEP, THESIS, du_max=3.0)
    assert free.rms_err < lim.rms_err <= rate.rms_err + 1e-6
    assert np.min(free.thrust) < 0.0  # without limits the optimum uses negative thrust to descend


@pytest.mark.parametrize("du_max", [None, 3.0])
def test_solution_satisfies_the_dynamics(du_max):
    r = oracle(STEP, THESIS, du_max=du_max)
    assert dynamics_residual(r, THESIS.mass_kg, THESIS.g, DT) < 1e-6
    assert r.alt[0] == pytest.approx(40.0) and r.vz[0] == pytest.approx(0.0, abs=1e-9)


def test_metrics_match_flight_metrics_definitions():
    r = oracle(STEP, THESIS)
    e = r.alt - r.terrain - 40.0
    assert r.rms_err == pytest.approx(np.sqrt(np.mean(e**2)), rel=1e-9)
    assert r.rss_err == pytest.approx(np.sqrt(np.sum(e**2)), rel=1e-9)
    assert len(r.x) == 1101 and r.x[-1] == pytest.approx(110.0)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="speed_mps"):
        oracle(FLAT, THESIS, speed_mps=0.0)


def test_real_terrain_and_preset_by_name():
    terrain = pytest.importorskip("sitl.terrain", reason="sitl.terrain not built yet")
    if not hasattr(terrain, "make_terrain"):
        pytest.skip("sitl.terrain.make_terrain not built yet")
    r = oracle("step", "thesis")
    assert 0.1 < r.rms_err < 1.5
    assert oracle("trapezoid", "thesis").rms_err < r.rms_err  # ramps are easier than a vertical face


def test_airframe_limits_hold_and_cost_tracking():
    free = oracle(STEP, THESIS, dt=0.02)
    lim = oracle(STEP, THESIS, dt=0.02, limits=True)  # thesis airframe file: climb 5, descent 3, 5 m/s^2
    assert lim.vz.max() <= 5.0 + 1e-3 and lim.vz.min() >= -3.0 - 1e-3
    acc = lim.thrust[:-1] / THESIS.mass_kg - THESIS.g
    assert acc.max() <= 5.0 + 1e-3 and acc.min() >= -5.0 - 1e-3
    assert lim.rms_err > free.rms_err + 0.05  # a 5 m face at 5 m/s costs more than at 10 g of thrust
    assert dynamics_residual(lim, THESIS.mass_kg, THESIS.g, 0.02) < 1e-4


def test_the_bounded_authority_band_holds_each_way_and_costs_tracking():
    lim = oracle(STEP, THESIS, dt=0.02, limits=True)
    # the thesis at 40 m: a held target may pull 4.47 m/s^2 up but only 2.13 down (tools.envelope)
    band = oracle(STEP, THESIS, dt=0.02, limits=True, band=(4.47, 2.13))
    acc = band.thrust[:-1] / THESIS.mass_kg - THESIS.g
    assert acc.max() <= 4.47 + 1e-3 and acc.min() >= -2.13 - 1e-3
    assert acc.min() < -2.0 and acc.max() > 4.3  # both limits are used: they bind
    assert band.rms_err > lim.rms_err + 0.02
    assert dynamics_residual(band, THESIS.mass_kg, THESIS.g, 0.02) < 1e-4


RAMPS = _Profile("ramps", lambda x: np.interp(x, [0, 50, 55, 75, 80, 200], [0, 0, 5, 5, 0, 0]))


def test_speed_free_pays_time_only_where_tracking_gains_more():
    """5 m ramps over 5 m need 10 m/s of climb at 10 m/s: slower, the 5 m/s limit can follow them."""
    const = oracle(RAMPS, THESIS, dt=0.05, limits=True)
    free = oracle(RAMPS, THESIS, dt=0.05, limits=True, speed_free=True, w_time=0.0, betas=(0.0, 0.6))
    assert free.t[-1] > const.t[-1] + 1.0  # free time: it slows down near the face ...
    assert free.rms_err < const.rms_err  # ... and tracks better (rms over a longer flight)
    v = np.diff(free.x) / np.diff(free.t)
    assert v.max() <= 10.0 + 1e-6 and free.x[-1] >= 110.0 - 1e-6  # never faster than asked, all the way
    costly = oracle(RAMPS, THESIS, dt=0.05, limits=True, speed_free=True, w_time=100.0, betas=(0.0, 0.6))
    assert costly.t[-1] == pytest.approx(const.t[-1]) and costly.rms_err == pytest.approx(const.rms_err)


def test_from_rest_the_speed_ramps_up_at_the_airframe_limit():
    """A hover start: the oracle starts at rest, speeds up at ``max_accel_mps2`` -- the flight's problem."""
    from companion.airframe import load_airframe

    a_x = load_airframe("thesis").max_accel_mps2
    moving = oracle(RAMPS, THESIS, dt=0.05, limits=True, speed_free=True, betas=(0.0,))
    rest = oracle(RAMPS, THESIS, dt=0.05, limits=True, speed_free=True, betas=(0.0,), v0_mps=0.0)
    v = np.diff(rest.x) / np.diff(rest.t)
    assert v[0] < 0.5 and v.max() == pytest.approx(10.0, abs=0.05)
    at_speed = int(np.argmax(v >= 10.0 - 1e-6))  # never faster up than the airframe's acceleration:
    assert rest.t[at_speed] == pytest.approx(10.0 / a_x, abs=0.3)  # 10 / a s ...
    assert rest.x[at_speed] == pytest.approx(100.0 / (2 * a_x), abs=1.0)  # ... over v^2 / 2a m
    # the ramp-up costs 10 m/s / (2 a) of flight time: v^2 / (2 a) of distance at half the speed
    assert rest.t[-1] - moving.t[-1] == pytest.approx(10.0 / (2 * a_x), abs=0.15)
    assert rest.x[-1] >= 110.0 - 1e-6 and rest.min_clear > 0.0

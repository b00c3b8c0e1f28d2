"""The tilted rangefinder: geometry from the true attitude, noise, dropouts, spikes, rate, seeding."""

import math

import numpy as np
import pytest

from sitl.dynamics import VehicleTruth, load_preset, make_model
from sitl.rangefinder import (
    Rangefinder,
    RangefinderConfig,
    beam_direction_world,
    sensor_quaternion,
)
from sitl.terrain import make_terrain

A45 = math.radians(45.0)
FLAT = make_terrain("flat")


def truth(x=0.0, alt=40.0, roll=0.0, pitch=0.0, yaw=0.0):
    return VehicleTruth(x, 0.0, alt, 0.0, 0.0, 0.0, roll, pitch, yaw, 0.0, 0.0, 0.0, 9.8)


def samples(cfg, n, seed=0, tr=None):
    rf = Rangefinder(cfg, seed=seed)
    tr = tr or truth()
    return [rf.sample(0.01 * k, tr, FLAT) for k in range(n)]


def qrot(q, v):
    w, x, y, z = q
    u = np.array([x, y, z])
    v = np.asarray(v, dtype=float)
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


@pytest.mark.parametrize("deg", [0.0, 20.0, 45.0, 60.0, 90.0])
def test_quaternion_maps_sensor_x_to_the_body_beam(deg):
    a = math.radians(deg)
    q = sensor_quaternion(a)
    assert sum(c * c for c in q) == pytest.approx(1.0)
    np.testing.assert_allclose(qrot(q, [1, 0, 0]), [math.sin(a), 0.0, math.cos(a)], atol=1e-12)


def test_beam_direction_compensates_pitch_roll_yaw():
    th = 0.1
    d = beam_direction_world(truth(pitch=th), A45)
    np.testing.assert_allclose(d, [math.sin(A45 + th), 0.0, -math.cos(A45 + th)], atol=1e-12)
    d = beam_direction_world(truth(roll=0.2), 0.0)  # right wing down: beam swings to the left (west)
    np.testing.assert_allclose(d, [0.0, -math.sin(0.2), -math.cos(0.2)], atol=1e-12)
    d = beam_direction_world(truth(yaw=math.pi / 2), A45)  # facing east
    np.testing.assert_allclose(d, [0.0, math.sin(A45), -math.cos(A45)], atol=1e-12)
    d = beam_direction_world(truth(0, 0, 0.3, -0.2, 1.0), 0.7)
    assert math.fsum(c * c for c in d) == pytest.approx(1.0)


def test_exact_distance_from_the_true_attitude():
    cfg = RangefinderConfig(noise="none")
    rf = Rangefinder(cfg)
    assert rf.sample(0.0, truth(), FLAT).distance_m == pytest.approx(40.0 * math.sqrt(2.0), rel=1e-12)
    r = rf.sample(0.0, truth(pitch=0.1), FLAT)
    assert r.distance_m == pytest.approx(40.0 / math.cos(A45 + 0.1), rel=1e-12)
    r = rf.sample(0.0, truth(roll=0.3), FLAT)  # 3-D: planar distance / length of the x-up projection
    dx, dy, du = beam_direction_world(truth(roll=0.3), A45)
    assert r.distance_m == pytest.approx(40.0 / -du, rel=1e-12)
    step = make_terrain("step")  # facing east, the beam sees the ground under the vehicle's x only
    r = rf.sample(0.0, truth(x=45.0, yaw=math.pi / 2), step)
    assert r.distance_m == pytest.approx(40.0 * math.sqrt(2.0), rel=1e-12)
    r = rf.sample(0.0, truth(x=20.0, alt=45.0), step)  # forward: lands on the 5 m top at x = 60
    assert r.true_m == pytest.approx(40.0 * math.sqrt(2.0), rel=1e-12)


def test_range_limits_give_no_return():
    cfg = RangefinderConfig(noise="none")
    r = Rangefinder(cfg).sample(0.0, truth(alt=60.0), FLAT)  # 84.9 m > 70 m
    assert r.distance_m is None and r.true_m is None and not r.dropout
    r = Rangefinder(cfg).sample(0.0, truth(alt=0.1), FLAT)  # 0.14 m < min 0.2 m
    assert r.distance_m is None and r.true_m == pytest.approx(0.1 * math.sqrt(2.0))
    r = Rangefinder(cfg).sample(0.0, truth(pitch=-A45 - 0.5 * math.pi), FLAT)  # pointing up
    assert r.distance_m is None and r.true_m is None


def test_uniform_noise_bounds_statistics_and_seeding():
    rs = samples(RangefinderConfig(), 10000, seed=1)
    err = np.array([r.distance_m - r.true_m for r in rs])
    assert np.abs(err).max() <= 0.5
    assert abs(err.mean()) < 0.015
    assert err.std() == pytest.approx(0.5 / math.sqrt(3.0), rel=0.03)
    assert [r.distance_m for r in samples(RangefinderConfig(), 50, seed=1)] == [r.distance_m for r in rs[:50]]
    assert [r.distance_m for r in samples(RangefinderConfig(), 50, seed=2)] != [r.distance_m for r in rs[:50]]


def test_gaussian_and_no_noise():
    rs = samples(RangefinderConfig(noise="gaussian", noise_m=0.3), 10000, seed=4)
    err = np.array([r.distance_m - r.true_m for r in rs])
    assert err.std() == pytest.approx(0.3, rel=0.03) and abs(err.mean()) < 0.01
    rs = samples(RangefinderConfig(noise="none"), 10)
    assert all(r.distance_m == r.true_m for r in rs)


def test_dropout_fraction():
    rs = samples(RangefinderConfig(dropout_prob=0.2), 10000, seed=5)
    drops = [r for r in rs if r.dropout]
    assert len(drops) / 10000 == pytest.approx(0.2, abs=0.016)  # 4 sigma of the binomial
    assert all(r.distance_m is None and r.true_m is not None for r in drops)
    assert all(r.distance_m is not None for r in rs if not r.dropout)


def test_spikes():
    rs = samples(RangefinderConfig(spike_prob=0.1, spike_m=20.0), 10000, seed=6)
    spikes = [r for r in rs if r.spike]
    assert len(spikes) / 10000 == pytest.approx(0.1, abs=0.012)
    off = np.array([r.distance_m - r.true_m for r in spikes])
    assert np.abs(off).max() <= 20.0 and np.abs(off).max() > 15.0
    assert all(0.2 <= r.distance_m <= 70.0 for r in spikes)


def test_rate_gating_on_the_simulated_clock():
    rf = Rangefinder(RangefinderConfig(rate_hz=100.0))
    assert rf.due(0.0)
    rf.sample(0.0, truth(), FLAT)
    assert not rf.due(0.005) and rf.due(0.01)
    rf = Rangefinder(RangefinderConfig(rate_hz=100.0))
    m = make_model("planar", load_preset("thesis"), alt=40.0)
    n, t, dt = 0, 0.0, 0.0025
    for k in range(400):  # 1 s of physics steps
        t = k * dt
        if rf.due(t):
            rf.sample(t, m.truth, FLAT)
            n += 1
    assert n == 100


def test_config_validation():
    with pytest.raises(ValueError, match="noise 'pink'"):
        RangefinderConfig(noise="pink")
    with pytest.raises(ValueError, match="orientation"):
        RangefinderConfig(orientation="yaw90")
    with pytest.raises(ValueError, match="dropout_prob"):
        RangefinderConfig(dropout_prob=1.5)
    with pytest.raises(ValueError, match="min_m < max_m"):
        RangefinderConfig(min_m=80.0)


# --- scheduled faults (sitl.rangefinder.faults) ------------------------------------------------
def _fly_level(faults, seconds=6.0, rate_hz=100.0, seed=0):
    """Samples of a 45 deg beam at 40 m over flat ground, at every 2.5 ms physics step when due."""
    from sitl.rangefinder import RangefinderConfig

    rf = Rangefinder(RangefinderConfig(noise="none", rate_hz=rate_hz), seed=seed, faults=faults)
    out = []
    for k in range(int(seconds / 0.0025)):
        t = 0.0025 * k
        if rf.due(t):
            out.append(rf.sample(t, truth(), FLAT))
    return rf, out


def test_fault_specs_parse_and_bad_ones_name_themselves():
    from sitl.rangefinder.faults import Fault, FaultSpecError, parse_fault

    assert parse_fault("dropout@20+2") == Fault("dropout", 20.0, 2.0)
    assert parse_fault("rate@1.5+0.5:2").param == 2.0 and parse_fault("spike@0+1").param == 20.0
    bads = [("drop@1+1", "choose one of"), ("stuck@1", "expected KIND@START"),
            ("stuck@1+0", "duration must be > 0"), ("rate@1+1:0", "value must be > 0")]  # fmt: skip
    for bad, match in bads:
        with pytest.raises(FaultSpecError, match=match):
            parse_fault(bad)


def test_dropout_silences_the_sensor_for_exactly_its_burst():
    rf, rs = _fly_level(["dropout@2+0.5", "dropout@4+0.1"])
    ts = np.array([r.t for r in rs])
    assert not np.any((ts >= 2.0) & (ts < 2.5)) and not np.any((ts >= 4.0) & (ts < 4.1))
    assert len(rs) == 600 - 50 - 10  # 100 Hz for 6 s, minus the two bursts
    assert [(round(t, 4), p, k) for t, p, k, _ in rf.faults.events] == [
        (2.0, "start", "dropout"), (2.5, "end", "dropout"), (4.0, "start", "dropout"), (4.1, "end", "dropout")
    ]  # fmt: skip


def test_no_return_stuck_and_spikes_change_the_reported_range_only():
    exact = 40.0 / math.cos(A45)
    _, rs = _fly_level(["no_return@1+1", "stuck@3+1", "spike@5+0.5:10"])
    by = {k: [r for r in rs if r.fault == k] for k in ("no_return", "stuck", "spike")}
    assert len(by["no_return"]) == 100 and all(r.distance_m is None and r.dropout for r in by["no_return"])
    stuck = {r.distance_m for r in by["stuck"]}
    assert len(by["stuck"]) == 100 and len(stuck) == 1 and stuck.pop() == pytest.approx(exact)
    offs = np.array([r.distance_m - exact for r in by["spike"]])
    assert len(offs) == 50 and np.all(np.abs(offs) <= 10.0) and offs.std() > 3.0  # uniform +-10 m: 5.8
    assert all(r.true_m == pytest.approx(exact) for r in rs)  # the truth never changes
    assert all(r.fault is None and r.distance_m == pytest.approx(exact) for r in rs if r.t < 1.0)


def test_rate_change_and_field_faults():
    rf, rs = _fly_level(["rate@1+2:10", "bad_fields@4+0.5", "wrong_orientation@5+0.5"])
    ts = np.array([r.t for r in rs])
    assert np.sum((ts >= 1.0) & (ts < 3.0)) == 20  # 10 Hz for 2 s
    bad = [r.fields for r in rs if r.fault == "bad_fields"]
    assert len(bad) == 50 and len(set(map(repr, bad))) == 6  # every kind of bad field drawn
    wrong = {r.fields for r in rs if r.fault == "wrong_orientation"}
    assert wrong == {(None, None, None, 25, (0.0,) * 4, None)}


def test_faults_are_deterministic_per_seed_and_leave_the_noise_alone():
    from sitl.rangefinder import RangefinderConfig
    from sitl.rangefinder.faults import random_faults

    a, b = random_faults(3, 6, 5.0, 60.0), random_faults(3, 6, 5.0, 60.0)
    assert a == b and a != random_faults(4, 6, 5.0, 60.0)
    assert all(0.1 <= f.duration_s <= 10.0 and 5.0 <= f.start_s < 60.0 for f in a)
    cfg = RangefinderConfig(noise="uniform", noise_m=0.5)

    def run(faults):
        rf = Rangefinder(cfg, seed=1, faults=faults)
        return [rf.sample(0.01 * k, truth(), FLAT).distance_m for k in range(200)]

    one, honest = run(["spike@0.5+0.5"]), run([])
    assert one == run(["spike@0.5+0.5"])  # same seed, same faults: the same readings
    assert one[:50] == honest[:50] and one[100:] == honest[100:]  # the noise sequence is unchanged
    assert one[50:100] != honest[50:100]


def test_the_simulator_sends_the_faults_and_records_them_in_its_truth_log(tmp_path):
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from companion.link.memory import pipe_pair
    from companion.log.reader import read_json_topic
    from sitl.sim import SimConfig, Simulator

    a, b = pipe_pair()
    faults = ("dropout@0.5+0.3", "bad_fields@1+0.2", "wrong_orientation@1.5+0.2")
    cfg = SimConfig(start_airborne=True, terrain="flat", noise="none", rf_faults=faults)
    parser = mavlink.MAVLink(None)
    sensor = []
    with Simulator(cfg, [a], truth_log_path=str(tmp_path / "t.mcap")) as sim:
        while sim.t < 2.0:
            sim.step_period()
            while data := b.recv():
                sensor += [m for m in parser.parse_buffer(data) or [] if m.get_type() == "DISTANCE_SENSOR"]
    ms = np.array([m.time_boot_ms for m in sensor])
    assert not np.any((ms >= 500) & (ms < 800)) and np.sum(ms < 500) == 50  # silent for the burst
    bad = [m for m in sensor if 1000 <= m.time_boot_ms < 1200]
    assert len(bad) == 20 and any(math.isnan(m.quaternion[0]) for m in bad)
    assert any(m.current_distance == 65535 for m in bad) and any(m.min_distance > m.max_distance for m in bad)
    wrong = [m for m in sensor if 1500 <= m.time_boot_ms < 1700]
    assert {(m.orientation, tuple(m.quaternion)) for m in wrong} == {(25, (0.0, 0.0, 0.0, 0.0))}
    rows = read_json_topic(tmp_path / "t.mcap", "/faults")
    assert [(r["phase"], r["kind"], round(r["t"], 2)) for r in rows] == [
        ("start", "dropout", 0.5), ("end", "dropout", 0.8), ("start", "bad_fields", 1.0),
        ("end", "bad_fields", 1.2), ("start", "wrong_orientation", 1.5), ("end", "wrong_orientation", 1.7),
    ]  # fmt: skip


def test_a_wrong_orientation_with_a_value_reports_a_custom_tilt_the_beam_does_not_have():
    import math

    from companion.ingest.decode import beam_from_quaternion
    from sitl.rangefinder import sensor_quaternion
    from sitl.rangefinder.faults import FaultSpecError, parse_fault

    rf, rs = _fly_level(["wrong_orientation@1+0.5:60"])
    wrong = [r for r in rs if r.fault == "wrong_orientation"]
    assert len(wrong) == 50 and {r.fields for r in wrong} == {
        (None, None, None, 100, sensor_quaternion(math.radians(60)), None)
    }
    bx, _, bz = beam_from_quaternion(wrong[0].fields[4])
    assert math.degrees(math.atan2(bx, bz)) == pytest.approx(60.0)  # what the companion will believe
    assert all(r.distance_m == pytest.approx(rs[0].distance_m, abs=1.5) for r in wrong)  # the beam is 45 deg
    with pytest.raises(FaultSpecError, match="below 80 deg"):
        parse_fault("wrong_orientation@1+1:85")

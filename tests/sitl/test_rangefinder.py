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

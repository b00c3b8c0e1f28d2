"""Filters, glitch hold/re-base, sensor health and stuck detection, with real numbers."""

import math

import numpy as np
import pytest

from companion.filter import (
    FilterConfig,
    GlitchFilter,
    HealthMonitor,
    LowPass,
    Median,
    StuckDetector,
    TerrainEstimator,
    make_smoother,
)
from companion.filter.estimator import FREE_MARGIN_M
from companion.messages import Attitude, Position, RangeSample, TerrainHit
from companion.terrain import TerrainMap
from companion.terrain.geometry import beam_world

DOWN = (0.0, 0.0, 1.0)
LEVEL = Attitude(t=0.0, roll=0.0, pitch=0.0, yaw=0.0)


@pytest.mark.parametrize(("fc", "dt"), [(5.0, 0.01), (5.0, 0.001), (1.0, 0.0137)])
def test_lowpass_step_response_63_percent_at_rc(fc, dt):
    lp = LowPass(fc)
    rc = 1.0 / (2 * math.pi * fc)
    lp.update(0.0, 0.0)
    y, t = 0.0, 0.0
    while t < rc - 1e-12:
        t = min(t + dt, rc)
        y = lp.update(t, 1.0)
    assert t == pytest.approx(rc)
    assert y == pytest.approx(1.0 - math.exp(-1.0), abs=1e-12)  # 0.632
    assert y == pytest.approx(0.632, abs=1e-3)


def test_lowpass_attenuates_noise_and_keeps_dc():
    rng = np.random.default_rng(1)
    lp = LowPass(5.0)
    out = [lp.update(0.01 * i, 3.0 + rng.uniform(-0.5, 0.5)) for i in range(2000)]
    tail = np.array(out[500:])
    assert abs(tail.mean() - 3.0) < 0.02
    assert tail.std() < 0.5 / math.sqrt(3) * 0.6  # uniform +-0.5 has sigma 0.289; 5 Hz at 100 Hz halves it


def test_thesis_lowpass_on_one_sample_does_nothing():
    # B.1: lpf = filter([1 0.88], 1, r) with r a single sample -> y[0] = 1 * r + 0.88 * 0 = r
    r = 56.3
    b = [1.0, 0.88]
    y0 = b[0] * r + b[1] * 0.0
    assert y0 == r


def test_median_rejects_a_single_spike():
    med = Median(5)
    xs = [0.0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0]
    assert [med.update(0.01 * i, x) for i, x in enumerate(xs)] == [0.0] * len(xs)
    m3 = Median(3)
    assert [m3.update(0, x) for x in (1.0, 3.0, 2.0, 8.0)] == [1.0, 2.0, 2.0, 3.0]


def test_make_smoother_rejects_unknown_kind():
    with pytest.raises(ValueError, match="kalman"):
        make_smoother("kalman")
    with pytest.raises(ValueError):
        FilterConfig(kind="kalman")


def flat_map(h=0.0, s0=0.0, s1=50.0):
    m = TerrainMap()
    for k in range(int(round((s1 - s0) / 0.1)) + 1):
        m.add_hit(s0 + 0.1 * k, h)
    return m


def test_glitch_single_6m_spike_is_held_and_dropped():
    m = flat_map()
    g = GlitchFilter(glitch_m=2.0, samples=3)
    out, status = g.update(TerrainHit(0.0, 50.1, 6.0, 0.1), m)
    assert (out, status) == ([], "held") and g.holding
    out, status = g.update(TerrainHit(0.01, 50.2, 0.05, 0.1), m)
    assert status == "dropped" and [o.h for o in out] == [0.05] and g.dropped == 1 and not g.holding


def test_glitch_real_5m_roof_accepted_on_the_third_sample():
    m = flat_map()
    g = GlitchFilter(glitch_m=2.0, samples=3)
    statuses = []
    for k in range(5):
        hit = TerrainHit(0.01 * k, 50.1 + 0.1 * k, 5.0 + 0.1 * (k % 2), 0.1)
        out, status = g.update(hit, m)
        statuses.append(status)
        for o in out:
            m.add_hit(o.s, o.h)
    assert statuses == ["held", "held", "rebased", "accepted", "accepted"]
    assert m.height_at(50.1) == pytest.approx(5.0)  # held hits were released, not lost
    assert g.rebases == 1


def test_glitch_inconsistent_glitches_never_rebase():
    m = flat_map()
    g = GlitchFilter(glitch_m=2.0, samples=3)
    statuses = [
        g.update(TerrainHit(0, 50.1 + 0.1 * k, h, 0.1), m)[1] for k, h in enumerate((6.0, 12.0, 20.0, 9.0))
    ]
    assert statuses == ["held"] * 4 and g.rebases == 0 and g.dropped == 3


def beam_down_flight(heights, spike_at=(), spike_m=6.0, alt=40.0, kind="none"):
    """Vertical sensor over ``heights`` (one per 0.1 m); ranges shortened by ``spike_m`` at ``spike_at``."""
    m = TerrainMap(behind_m=200.0)
    est = TerrainEstimator(FilterConfig(kind=kind, stuck_s=0.0), m)
    for i, h in enumerate(heights):
        x, t = 0.1 * i, 0.01 * i
        r = alt - h - (spike_m if i in spike_at else 0.0)
        est.on_range(
            RangeSample(t=t, distance_m=r, min_m=0.2, max_m=70.0, beam_body=DOWN),
            LEVEL,
            Position(t=t, x=x, y=0.0, z=-alt, vx=10.0, vy=0.0, vz=0.0),
        )
    return m, est


def test_estimator_vertical_sensor_ignores_bush_follows_roof():
    xs = np.arange(0, 1001) * 0.1
    heights = np.where((xs >= 50.0 - 1e-9) & (xs <= 80.0 + 1e-9), 5.0, 0.0)  # the thesis step
    # a 6 m "bush" at 30 m and one on the roof at 70 m
    m, est = beam_down_flight(heights, spike_at=(300, 700))
    w = m.window(0.0, 100.0)
    assert w.known[(w.s > 0.25) & (w.s < 99.75)].all()  # spikes dropped, the gap joined
    assert np.max(np.abs(w.h[(w.s > 0.25) & (w.s < 49.95)])) == 0.0
    assert np.allclose(w.h[(w.s > 50.0) & (w.s < 80.0)], 5.0)
    assert abs(w.s[np.argmax(w.h > 2.5)] - 50.0) <= 0.1 + 1e-9  # roof followed, edge within one cell
    assert np.max(w.upper[w.known]) == 5.0  # the 6 m spikes never reached the map
    assert est.counters["glitch_dropped"] == 2
    assert est.counters["glitch_rebased"] == 3  # first hits, up the roof, down the far side


def test_estimator_gates_against_a_confident_cell():
    m = TerrainMap()
    for _ in range(3):
        m.add_hit(40.0, 0.0)
    est = TerrainEstimator(FilterConfig(gate_m=8.0), m)
    pos = Position(t=1.0, x=40.0, y=0.0, z=-40.0, vx=0.0, vy=0.0, vz=0.0)
    smp = RangeSample(t=1.0, distance_m=30.0, min_m=0.2, max_m=70.0, beam_body=DOWN)  # h = 10, 10 m off
    assert est.on_range(smp, LEVEL, pos) is None
    assert est.counters["gated"] == 1 and m.count_at(40.0) == 3


def test_no_return_counted_nothing_written():
    m = TerrainMap()
    est = TerrainEstimator(FilterConfig(), m)
    pos = Position(t=1.0, x=0.0, y=0.0, z=-40.0, vx=10.0, vy=0.0, vz=0.0)
    assert est.on_range(RangeSample(1.0, None, 0.2, 70.0, DOWN), LEVEL, pos) is None
    assert est.counters["no_return"] == 1 and m.hits == 0


def test_health_healthy_after_exactly_3_good_unhealthy_after_1s():
    hm = HealthMonitor(healthy_after=3, timeout_s=1.0)
    hm.good(0.00)
    hm.good(0.01)
    assert hm.state == "init" and not hm.healthy
    hm.good(0.02)
    assert hm.healthy
    hm.tick(1.02)
    assert hm.healthy  # exactly 1.00 s: not yet
    hm.tick(1.03)
    assert hm.state == "unhealthy" and not hm.healthy
    hm.good(1.04)
    hm.bad(1.05, "no return")  # breaks the streak
    hm.good(1.06)
    hm.good(1.07)
    assert not hm.healthy
    hm.good(1.08)
    assert hm.healthy
    assert [e[1].split(":")[0] for e in hm.events] == [
        "rangefinder init -> healthy",
        "rangefinder healthy -> unhealthy",
        "rangefinder unhealthy -> healthy",
    ]
    assert "1.01 s" in hm.events[1][1]


def test_health_times_out_with_no_reading_at_all():
    hm = HealthMonitor()
    hm.tick(10.0)
    hm.tick(11.5)
    assert hm.state == "unhealthy" and "since start" in hm.reason


def test_stuck_detector_needs_a_frozen_range_the_vehicle_motion_says_must_change():
    sd = StuckDetector(stuck_s=3.0, tol_m=0.02, motion_m=1.0)
    # hovering 40 m over flat ground: a constant range, a constant implied ground height -> healthy
    assert not any(sd.update(0.1 * i, 40.0, 0.0) for i in range(300))
    # the range freezes at 40 m while the vehicle climbs at 1 m/s: the implied ground climbs with it
    flags = [sd.update(30.0 + 0.1 * i, 40.0, 0.1 * i) for i in range(1, 60)]
    assert flags.index(True) == 10  # the ground it implies moved 1.1 m (> 1 m) within 3 s of frozen range
    assert not sd.update(36.0, 46.0, 0.0)  # it reads again (the range moved): cleared at once
    sd.reset()
    assert not sd.stuck
    # climbing with a working sensor: the range grows, the ground stays put -> never stuck
    assert not any(sd.update(0.1 * i, 40.0 + 0.1 * i, 0.0) for i in range(300))


def test_two_readings_either_side_of_a_gap_are_not_a_frozen_range():
    """Issue 20's take-off on a 30 % downslope (slope_takeoff seed 2): the 45 deg beam at the edge of its 70 m
    reach read 69.75 m at 13.73 s, nothing for 3.7 s of climb (out of reach), then 69.74 m at 17.42 s at 9 m
    more altitude -- two readings 1 cm apart over 3.7 s, the ground they imply 6.5 m apart: "stuck", a hold
    and 4.5 s of sensor loss. A stuck sensor keeps sending; after a gap the window starts again."""
    sd = StuckDetector(stuck_s=3.0, tol_m=0.02, motion_m=1.0)  # max_gap_s: 1 s, the health timeout
    ranges = [69.0, 68.75, 69.15, 68.8, 69.67, 69.6, 69.56, 69.26, 69.65, 69.14, 69.5, 69.91, 69.72, 69.75]
    for i, r in enumerate(ranges):  # 100 Hz at the edge of the reach, as logged in that flight
        assert not sd.update(13.602 + 0.01 * i, r, -18.5)
    assert not sd.update(17.42, 69.74, -18.5 + 6.5) and not sd.stuck
    # the same sensor frozen at 69.74 m from then on while the vehicle keeps climbing: stuck 3 s later
    flags = [sd.update(17.42 + 0.1 * i, 69.74, -12.0 + 0.3 * i) for i in range(1, 40)]
    assert flags.index(True) == 29  # 3.0 s after 17.42 s


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stuck_detector_matches_the_spreads_over_its_window(seed):
    """The O(1) running max/min give what max - min over the last stuck_s give, for range and ground."""
    rng = np.random.default_rng(seed)
    sd = StuckDetector(stuck_s=0.5, tol_m=0.05, motion_m=0.3)
    buf, t = [], 0.0
    for _ in range(3000):
        t += rng.uniform(0.001, 0.03)
        r = 30.0 + (rng.uniform(-0.04, 0.04) if rng.random() < 0.9 else rng.uniform(-1.0, 1.0))
        h = rng.uniform(-0.4, 0.4)
        got = sd.update(t, r, h)
        buf.append((t, r, h))
        while len(buf) > 1 and t - buf[1][0] >= 0.5:
            buf.pop(0)
        rs, hs = [x[1] for x in buf], [x[2] for x in buf]
        assert got == (t - buf[0][0] >= 0.5 and max(rs) - min(rs) <= 0.05 and max(hs) - min(hs) > 0.3)
    sd.reset()
    assert not sd.update(t + 1.0, 30.0, 10.0) and not sd.stuck


TILT = math.radians(45.0)
BEAM45 = (math.sin(TILT), 0.0, math.cos(TILT))


def _cm(r: float) -> float:
    return round(r * 100.0) / 100.0  # ArduCopter's rangefinder: 1 cm resolution


def _fly(est, seconds: float, alt, vx: float, pitch, frozen: float | None = None, t0: float = 0.0) -> list:
    """10 Hz samples of a 45 deg beam over flat ground at height 0; ``alt(t)``, ``pitch(t)``; ``frozen``:
    the sensor repeats this value instead. Returns the health after each sample."""
    out = []
    for i in range(int(seconds * 10)):
        t = t0 + 0.1 * i
        att = Attitude(t=t, roll=0.0, pitch=pitch(t), yaw=0.0)
        _n, _e, d = beam_world(att, BEAM45)
        pos = Position(t=t, x=vx * t, y=0.0, z=-alt(t), vx=vx, vy=0.0, vz=0.0)
        r = frozen if frozen is not None else _cm(alt(t) / d)
        est.on_range(RangeSample(t, r, 0.2, 70.0, BEAM45, variance=1e-4), att, pos)
        out.append(est.health)
    return out


@pytest.mark.parametrize("vx", [0.0, 10.0])
def test_a_constant_range_over_flat_ground_at_constant_height_is_healthy(vx):
    """Hovering or cruising level at 40 m over flat ground, as ArduCopter's SITL rangefinder reports it
    (10 Hz, 1 cm): 56.57 m, constant for 60 s. The old 'constant while moving = stuck' rule flagged it."""
    est = TerrainEstimator(FilterConfig(kind="none"), TerrainMap())
    hs = _fly(est, 60.0, lambda t: 40.0, vx, lambda t: 0.0)
    assert all(h.healthy and not h.stuck for h in hs[3:])
    assert est.counters["accepted"] == 600 and not any("stuck" in e for _, e in est.pop_events())


def test_a_frozen_range_while_the_vehicle_climbs_is_stuck():
    est = TerrainEstimator(FilterConfig(kind="none"), TerrainMap())
    assert _fly(est, 10.0, lambda t: 40.0, 10.0, lambda t: 0.0)[-1].healthy
    # climbing at 3 m/s from 40 m, the sensor frozen at its last reading (56.57 m, as in level flight)
    climb = _fly(est, 10.0, lambda t: 40.0 + 3.0 * (t - 10.0), 10.0, lambda t: 0.0, frozen=56.57, t0=10.0)
    first = next(i for i, h in enumerate(climb) if h.stuck)
    # the range has not changed for > 3 s (stuck_s); stuck once the climb moved the implied ground by more
    # than 1 m (stuck_motion_m): 0.9 m after 0.3 s, 1.2 m after 0.4 s
    assert first == 4
    h = climb[-1]
    assert h.stuck and not h.healthy and h.state == "stuck" and "vertically" in h.reason
    texts = [e for _, e in est.pop_events()]
    assert texts[0].startswith("rangefinder init -> healthy") and texts[1].startswith("rangefinder stuck")
    # the same climb with a working sensor: the range grows 2.83 m/s, never stuck
    est2 = TerrainEstimator(FilterConfig(kind="none"), TerrainMap())
    assert not any(h.stuck for h in _fly(est2, 20.0, lambda t: 40.0 + 2.0 * t, 10.0, lambda t: 0.0))


def test_a_frozen_range_while_the_vehicle_pitches_is_stuck():
    """Hovering at 40 m, pitching nose down at 0.1 rad/s: the 45 deg beam tilts further from vertical and
    must read longer (40 / cos(45 deg + a)); frozen at 56.57 m, the ground it implies rises by
    56.57 (cos 45 deg - cos(45 deg + a)) = 40 a: 0.8 m at a = 0.02 rad, 1.2 m at 0.03 rad (> 1 m)."""
    est = TerrainEstimator(FilterConfig(kind="none"), TerrainMap())
    assert _fly(est, 5.0, lambda t: 40.0, 0.0, lambda t: 0.0)[-1].healthy
    pitch = lambda t: -0.1 * (t - 5.0)  # noqa: E731 - nose down 0.1 rad/s
    hs = _fly(est, 4.0, lambda t: 40.0, 0.0, pitch, frozen=56.57, t0=5.0)
    assert next(i for i, h in enumerate(hs) if h.stuck) == 3
    # the same pitch-down with a working sensor: never stuck
    est2 = TerrainEstimator(FilterConfig(kind="none"), TerrainMap())
    _fly(est2, 5.0, lambda t: 40.0, 0.0, lambda t: 0.0)
    assert not any(h.stuck for h in _fly(est2, 4.0, lambda t: 40.0, 0.0, pitch, t0=5.0))


def test_estimator_health_snapshot_follows_every_change():
    """health is cached between changes; each change (streak, timeout, glitch hold) shows at once."""
    m = TerrainMap()
    est = TerrainEstimator(FilterConfig(kind="none"), m)
    pos = Position(t=0.0, x=0.0, y=0.0, z=-40.0, vx=0.0, vy=0.0, vz=0.0)
    assert est.health.state == "init" and est.health is est.health
    for i in range(3):
        est.on_range(RangeSample(0.01 * i, 40.0, 0.2, 70.0, DOWN), LEVEL, pos)
    h = est.health
    assert h.healthy and h.last_good_t == pytest.approx(0.02) and not h.glitching
    est.on_range(RangeSample(0.03, 40.0, 0.2, 70.0, DOWN), LEVEL, pos)
    assert est.health.last_good_t == pytest.approx(0.03)
    est.on_range(RangeSample(0.04, 35.0, 0.2, 70.0, DOWN), LEVEL, pos)  # a 5 m jump: held
    assert est.health.glitching
    est.tick(1.5)
    assert not est.health.healthy and est.health.state == "unhealthy"


def test_estimator_tick_times_out():
    m = TerrainMap()
    est = TerrainEstimator(FilterConfig(), m)
    pos = Position(t=0.0, x=0.0, y=0.0, z=-40.0, vx=10.0, vy=0.0, vz=0.0)
    for i in range(3):
        est.on_range(RangeSample(0.01 * i, 40.0, 0.2, 70.0, DOWN), LEVEL, pos)
    assert est.health.healthy
    est.tick(1.02)
    assert est.health.healthy
    est.tick(1.5)
    assert not est.health.healthy and est.health.state == "unhealthy"


def test_position_is_moved_to_the_range_sample_time():
    m = TerrainMap()
    est = TerrainEstimator(FilterConfig(kind="none", glitch_samples=1), m)
    pos = Position(t=1.00, x=0.0, y=0.0, z=-40.0, vx=10.0, vy=0.0, vz=-2.0)  # climbing 2 m/s
    beam = (math.sqrt(0.5), 0.0, math.sqrt(0.5))
    hit = est.on_range(RangeSample(1.02, 56.569, 0.2, 70.0, beam), LEVEL, pos)
    # 20 ms later the vehicle is 0.2 m further and 0.04 m higher
    assert hit.s == pytest.approx(0.2 + 40.0, abs=1e-3)
    assert hit.h == pytest.approx(0.04, abs=1e-3)
    late = est.on_range(
        RangeSample(2.0, 56.569, 0.2, 70.0, beam), LEVEL, pos
    )  # 1 s: too old to trust a model
    assert late.s == pytest.approx(40.0, abs=1e-3)


TILTED = (math.sin(math.radians(45.0)), 0.0, math.cos(math.radians(45.0)))


def test_no_return_is_free_space_and_a_good_reading():
    """The whole 70 m beam crossed air: every cell under it is bounded by the beam's height there."""
    m = TerrainMap()
    est = TerrainEstimator(FilterConfig(no_return_confirm_s=0.0), m)  # at once (the streak: below)
    for k in range(3):
        t = 1.0 + 0.01 * k
        pos = Position(t=t, x=0.0, y=0.0, z=-40.0, vx=0.0, vy=0.0, vz=0.0)
        assert est.on_range(RangeSample(t, None, 0.2, 70.0, TILTED), LEVEL, pos) is None
    assert est.counters["no_return"] == 3 and m.hits == 0
    assert est.health.healthy  # information, not loss
    w = m.window(0.0, 60.0)
    reach = (70.0 - FREE_MARGIN_M) * math.sin(math.radians(45.0))  # 48.79 m
    bounded = np.isfinite(w.free)
    assert abs(w.s[bounded].max() - reach) <= 0.1
    # the bound is the beam's height (40 - s at 45 deg), taken at the cell's far edge
    inner = bounded & (w.s < reach - 0.1)
    np.testing.assert_allclose(w.free[inner], 40.0 - (w.s[inner] + 0.05), atol=1e-9)
    assert not w.known.any()


def test_a_hit_bounds_the_cells_its_beam_crossed():
    m = TerrainMap()
    est = TerrainEstimator(FilterConfig(kind="none"), m)
    for k in range(3):  # the glitch filter writes the first hits once three agree
        t = 1.0 + 0.01 * k
        pos = Position(t=t, x=0.0, y=0.0, z=-40.0, vx=0.0, vy=0.0, vz=0.0)
        est.on_range(
            RangeSample(t, 40.0 * math.sqrt(2.0), 0.2, 70.0, TILTED), LEVEL, pos
        )  # ground 0, 40 m on
    w = m.window(0.0, 45.0)
    assert m.height_at(40.0) == pytest.approx(0.0, abs=1e-9)
    # free air up to 1 m of beam short of the hit (0.71 m along track), never below the ground
    bounded = np.isfinite(w.free)
    assert w.s[bounded].max() == pytest.approx(39.3, abs=0.11)
    assert w.free[bounded].min() > 0.6


def test_no_return_through_known_ground_is_invalid():
    """A no-return whose beam would pass 10 m under ground the map knows is a broken sensor, not air."""
    m = TerrainMap()
    for s in np.arange(20.0, 30.0, 0.1):
        for _ in range(3):
            m.add_hit(float(s), 25.0)  # a ridge 25 m high, 20-30 m ahead: the beam is at 10-20 m there
    est = TerrainEstimator(FilterConfig(), m)
    pos = Position(t=1.0, x=0.0, y=0.0, z=-40.0, vx=0.0, vy=0.0, vz=0.0)
    est.on_range(RangeSample(1.0, None, 0.2, 70.0, TILTED), LEVEL, pos)
    assert est.counters["no_return_through_ground"] == 1 and est.counters["no_return"] == 0
    assert not np.isfinite(m.window(0.0, 60.0).free).any()


def test_a_no_return_on_the_pad_or_right_after_a_short_range_writes_no_free_air():
    """Standing on the ground the 45 deg beam reads nothing (the ground is closer than the 0.2 m minimum: the
    SITL, like most rangefinders, reports that as no return). Taken for free air it bounded the ground 30 m
    ahead 30 m below the pad -- the envelope planner saw no wall and took off into a face 30 m ahead
    (wall_takeoff seed 100, 5 m). Too close proves nothing; once the beam reads far, a no-return is air."""
    m = TerrainMap()
    est = TerrainEstimator(FilterConfig(kind="none", no_return_confirm_s=0.0), m)
    for k in range(100):  # 1 s on the pad (alt 0), no return
        t = 0.01 * k
        est.on_range(
            RangeSample(t, None, 0.2, 70.0, TILTED), LEVEL, Position(t, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        )
    assert est.counters["no_return_near"] == 100 and est.counters["no_return"] == 0
    assert not np.isfinite(m.window(-5.0, 60.0).free).any()  # no bound anywhere
    # climbing: 1.0 m then 5 m range with returns; then a no-return right after the short one: near again
    pos = Position(1.0, 0.0, 0.0, -0.7, 0.0, 0.0, -1.0)
    est.on_range(RangeSample(1.0, 1.0, 0.2, 70.0, TILTED), LEVEL, pos)
    est.on_range(RangeSample(1.01, None, 0.2, 70.0, TILTED), LEVEL, pos)
    assert est.counters["no_return_near"] == 101 and not np.isfinite(m.window(2.0, 60.0).free).any()
    high = Position(2.0, 0.0, 0.0, -30.0, 0.0, 0.0, 0.0)
    est.on_range(RangeSample(2.0, 42.4, 0.2, 70.0, TILTED), LEVEL, high)  # ground 0 seen from 30 m
    est.on_range(RangeSample(2.01, None, 0.2, 70.0, TILTED), LEVEL, high)  # then nothing: free air
    assert est.counters["no_return"] == 1
    w = m.window(35.0, 45.0)
    assert np.isfinite(w.free).all() and w.free.max() < -4.0  # the 70 m beam bounds the ground there
    assert est.health.healthy  # every no-return counted as a good reading, near or not


def test_the_gate_lets_a_vehicle_climbing_in_front_of_a_face_see_the_face_up_to_its_top():
    """A 45 deg beam 1.55 m in front of a 17 m face, the vehicle climbing: every hit lands in the face's
    cell, each higher than the last. Gated against the cell's mean (8.5 m half-way up) the upper face was
    rejected for 1 s: 'unhealthy', sensor loss (wall_takeoff seed 102, 5 m). Above, the gate is the highest
    sample; below, the mean: a spike either way is still rejected."""
    m = TerrainMap()
    est = TerrainEstimator(FilterConfig(kind="none"), m)
    d = math.cos(math.radians(45.0))
    r = 1.55 / math.sin(math.radians(45.0))  # 2.19 m to the face
    for k in range(171):  # 0.1 m of climb per sample, the beam's hit 1.55 - 1.55 = up the face
        t, alt = 1.0 + 0.01 * k, 1.55 + 0.1 * k
        pos = Position(t, 8.25, 0.0, -alt, 0.0, 0.0, -10.0)
        est.on_range(RangeSample(t, r, 0.2, 70.0, TILTED), LEVEL, pos)
    assert est.counters["gated"] == 0 and est.health.healthy
    assert m.highest(9.75, 9.85) == pytest.approx(1.55 + 17.0 - r * d, abs=0.11)  # the face's top: 17 m
    assert m.height_at(9.8) < 10.0  # its mean half-way up
    for k, h in enumerate((17.0 + 8.5, m.height_at(9.8) - 8.5)):  # a spike above the top, one below the mean
        t = 3.0 + 0.01 * k  # the same 2.19 m range into the face's cell, from where it lands at that height
        est.on_range(
            RangeSample(t, r, 0.2, 70.0, TILTED), LEVEL, Position(t, 8.25, 0.0, -(h + r * d), 0, 0, 0)
        )
    assert est.counters["gated"] == 2


def test_a_slow_sensors_reading_repeated_at_the_stream_rate_is_one_measurement_for_the_stuck_detector():
    """An SF11/C (20 Hz) sent at the 100 Hz stream rate, as ArduPilot sends its latest reading: 3 s of a
    constant true range over flat ground, then the vehicle pitches up fast. The repeats of the last
    reading, judged with the newer attitude, implied ground 1 m up: 'stuck', a hold (tests/
    test_rangefinder_flights.py, sf11-c). A repeat (the same sensor time) is not a new measurement."""
    est = TerrainEstimator(FilterConfig(kind="none"), TerrainMap())
    pitch = lambda t: 0.0 if t < 3.0 else -0.8 * (t - 3.0)  # noqa: E731 (nose up at 0.8 rad/s)
    for i in range(330):  # 100 Hz messages of 20 Hz readings
        t = 0.01 * i
        ts = 0.05 * (i // 5)  # the reading's own time
        att = Attitude(t=t, roll=0.0, pitch=pitch(t), yaw=0.0)
        _n, _e, d = beam_world(Attitude(t=ts, roll=0.0, pitch=pitch(ts), yaw=0.0), BEAM45)
        pos = Position(t=t, x=0.0, y=0.0, z=-40.0, vx=0.0, vy=0.0, vz=0.0)
        est.on_range(RangeSample(ts, _cm(40.0 / d), 0.2, 70.0, BEAM45, variance=1e-4), att, pos)
        assert not est.health.stuck, t


def test_a_long_spike_the_glitch_filter_drops_writes_no_free_air_and_a_real_surface_it_releases_does():
    """4 m up, 45 deg beam, ground 0 seen 4 m ahead. One 20.5 m outlier (SITL spike) lands 14.5 m ahead
    where nothing is known: held, then dropped by the next consistent hit. Its beam's free air, written
    before the verdict, had bounded the cells 4-14 m ahead 10 m under the ground (a take-off from a hollow:
    the envelope planner saw no wall, flew at 5 m/s into the rising slope). Dropped, it bounds nothing;
    three agreeing far hits (ground past a crest) are released, with their free air."""
    m = TerrainMap()
    est = TerrainEstimator(FilterConfig(kind="none"), m)
    pos = Position(t=1.0, x=0.0, y=0.0, z=-4.0, vx=0.0, vy=0.0, vz=0.0)
    near = 4.0 * math.sqrt(2.0)
    for k in range(5):
        est.on_range(RangeSample(1.0 + 0.01 * k, near, 0.2, 70.0, TILTED), LEVEL, pos)
    assert m.height_at(4.0) == pytest.approx(0.0, abs=1e-9)
    assert not np.isfinite(m.window(4.5, 30.0).free).any()  # nothing is known past the hits
    est.on_range(RangeSample(1.05, 20.5, 0.2, 70.0, TILTED), LEVEL, pos)  # the spike: held
    assert est.glitch.holding and not np.isfinite(m.window(4.5, 30.0).free).any()
    est.on_range(RangeSample(1.06, near, 0.2, 70.0, TILTED), LEVEL, pos)  # ground again: spike dropped
    assert est.counters["glitch_dropped"] == 1 and not est.glitch.holding
    assert not np.isfinite(m.window(4.5, 30.0).free).any()  # its beam bounded nothing
    far = 20.0 * math.sqrt(2.0)  # a real surface 16 m lower, 20 m ahead, three readings in a row
    for k in range(3):
        est.on_range(RangeSample(1.1 + 0.01 * k, far, 0.2, 70.0, TILTED), LEVEL, pos)
    assert est.counters["glitch_rebased"] >= 1 and m.height_at(20.0) == pytest.approx(-16.0, abs=1e-9)
    w = m.window(5.0, 19.0)
    assert np.isfinite(w.free).all() and w.free.max() < 0.0  # released with the free air its beams crossed


def test_a_no_return_right_after_a_long_spike_is_judged_by_the_grounds_range():
    """Taking off under a crest, 1.8 m up: the ground 1.0 m away along the beam (near the 0.2 m minimum),
    then an 18.5 m outlier, then no return. Judged by the spike's range the no-return was free air out to
    the 70 m beam's end (49 m ahead, far under the crest): the planner flew at 7.7 m/s into it. The newest
    range the glitch filter let through (1.0 m) says the surface may be too close to measure: no free air."""
    m = TerrainMap()
    est = TerrainEstimator(FilterConfig(kind="none"), m)
    pos = Position(t=1.0, x=0.0, y=0.0, z=-3.0, vx=0.0, vy=0.0, vz=0.0)  # 3 m: above the pad's test
    for k in range(4):
        est.on_range(RangeSample(1.0 + 0.01 * k, 1.0, 0.2, 70.0, TILTED), LEVEL, pos)  # a bank close by
    est.on_range(RangeSample(1.05, 18.5, 0.2, 70.0, TILTED), LEVEL, pos)  # the spike: held
    est.on_range(RangeSample(1.06, None, 0.2, 70.0, TILTED), LEVEL, pos)
    assert est.counters["no_return_near"] == 1 and est.counters["no_return"] == 0
    assert not np.isfinite(m.window(1.0, 60.0).free).any()
    # from high up, a no-return after a long ground range is free air -- as far as the beam stays above
    # the lowest ground the map knows (0 m, seen 30 m ahead): past it the beam would have hit such ground
    high = Position(t=2.0, x=0.0, y=0.0, z=-30.0, vx=0.0, vy=0.0, vz=0.0)
    for k in range(4):
        est.on_range(RangeSample(2.0 + 0.01 * k, 30.0 * math.sqrt(2.0), 0.2, 70.0, TILTED), LEVEL, high)
    est.on_range(RangeSample(2.05, None, 0.2, 70.0, TILTED), LEVEL, high)
    assert est.counters["no_return"] == 1 and est.counters["no_return_clipped"] == 1
    assert np.isfinite(m.window(2.0, 29.0).free).all() and not np.isfinite(m.window(30.5, 60.0).free).any()

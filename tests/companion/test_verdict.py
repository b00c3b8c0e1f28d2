"""companion.verdict: a mission flown to its end and still not the one asked (issue 21, part 0)."""

import math
import re

import pytest

from companion.verdict import HIGH_MAX_S, SPEED_FRACTION, Verdict, high_band_m


def fly(v: Verdict, seconds: float, clearance, speed=lambda t: 10.0, rate_hz: float = 50.0) -> Verdict:
    s = 0.0
    for k in range(int(seconds * rate_hz)):
        t = k / rate_hz
        v.add(t, s, clearance(t), speed(t))
        s += speed(t) / rate_hz
    return v


def test_the_band_is_half_the_clearance_and_at_least_two_metres():
    assert high_band_m(40.0) == 20.0 and high_band_m(5.0) == 2.5 and high_band_m(3.0) == 2.0


def test_a_good_flight_has_no_reason():
    v = fly(Verdict(40.0, 10.0, 10.0), 12.0, lambda t: 40.0 + (5.0 if 3 <= t < 9 else 0.0))
    assert v.reasons() == [] and v.failure() is None
    assert v.cruise_speed_mps == pytest.approx(10.0) and v.min_clear == 40.0 and v.high_s == 0.0


def test_below_the_floor_names_where():
    v = fly(Verdict(5.0, 1.25, 10.0), 12.0, lambda t: 0.06 if 5.0 <= t < 5.1 else 5.0)
    assert v.failure() == "below the floor: clearance 0.06 m < min 1.25 m at 50.0 m, t = 5.00 s"
    assert v.summary()["below_floor"]


def test_too_high_counts_the_longest_stretch_above_the_band():
    # the flight: asked 5 m, at 22.5 m: the band is 2.5 m; a stretch of HIGH_MAX_S is allowed
    ok = fly(Verdict(5.0, 1.25, 10.0), 20.0, lambda t: 22.5 if 2.0 <= t < 2.0 + HIGH_MAX_S - 0.1 else 5.0)
    assert ok.failure() is None and ok.high_s == pytest.approx(HIGH_MAX_S - 0.12, abs=0.02)
    # two stretches of 4 s do not add up; one of 13 s fails
    two = fly(Verdict(5.0, 1.25, 10.0), 20.0, lambda t: 8.0 if (1 <= t < 5 or 7 <= t < 11) else 5.0)
    assert two.failure() is None and two.high_s == pytest.approx(3.98, abs=0.02)
    bad = fly(Verdict(5.0, 1.25, 10.0), 20.0, lambda t: 22.5 if t >= 6.0 else 5.0)
    assert bad.high_s == pytest.approx(13.98) and bad.failure() == (
        "too high: more than 2.5 m above the asked 5 m for 14.0 s (at most 5 s) from 60.0 m, t = 6.00 s"
    )
    # exactly at the band is not above it; an unknown clearance neither starts nor ends a stretch
    edge = fly(Verdict(5.0, 1.25, 10.0), 20.0, lambda t: 7.5)
    assert edge.failure() is None
    gaps = fly(Verdict(5.0, 1.25, 10.0), 20.0, lambda t: None if int(t * 10) % 2 else 9.0)
    assert gaps.high_s == pytest.approx(19.9, abs=0.05) and gaps.failure().startswith("too high")


def test_slow_is_judged_on_the_cruise_not_the_start_from_rest():
    ramp = lambda t: min(2.0 * t, 10.0)  # noqa: E731
    assert fly(Verdict(40.0, 10.0, 10.0), 20.0, lambda t: 40.0, ramp).failure() is None
    crawl = fly(Verdict(40.0, 10.0, 10.0), 20.0, lambda t: 40.0, lambda t: 3.05)
    assert crawl.failure() == f"slow: never reached {SPEED_FRACTION:.0%} of the asked 10 m/s"
    # at speed, then 4 s stopped at a wall: to the last sample (t = 19.98 s) 159.8 m in 19.98 s, 8.0 m/s
    stop = lambda t: 0.0 if 6.0 <= t < 10.0 else 10.0  # noqa: E731
    v = fly(Verdict(40.0, 10.0, 10.0), 20.0, lambda t: 40.0, stop)
    assert v.cruise_speed_mps == pytest.approx((19.98 - 4.0) * 10.0 / 19.98, rel=1e-9)
    assert (
        v.failure() == f"slow: cruised {v.cruise_speed_mps:.2f} m/s of the asked 10 m/s (at least 90% needed)"
    )
    # without an asked speed (a mission that only holds the height) speed is not judged
    assert fly(Verdict(40.0, 10.0, None), 5.0, lambda t: 40.0, lambda t: 0.0).failure() is None


def test_reasons_come_most_severe_first():
    v = fly(Verdict(5.0, 1.25, 10.0), 20.0, lambda t: 0.5 if t < 1 else 20.0, lambda t: 2.0)
    r = v.reasons()
    assert [x.split(":")[0] for x in r] == ["below the floor", "slow", "too high"] and v.failure() == r[0]


def test_given_the_acceleration_a_mission_that_held_before_it_got_up_to_speed_is_slow():
    # real PX4, position, 10 m/s (make test-real under load): two stale holds while it accelerated, then
    # 9.x m/s to the end: the cruise from first reaching 90 % looked fine, the mission took twice as long
    ramp = lambda t: min(1.5 * t, 10.0)  # noqa: E731
    good = fly(Verdict(10.0, 2.5, 10.0, accel_mps2=1.5), 14.0, lambda t: 10.0, ramp)
    # 100 m from rest at 1.5 m/s^2: 6.67 s to 10 m/s (33.3 m), then 6.67 s: the ideal is 13.33 s
    assert good.ideal_s == pytest.approx(10.0 / 1.5 + (good._last[1] - 100.0 / 3.0) / 10.0, rel=1e-9)
    assert good.failure() is None
    held = lambda t: 0.0 if 2.0 <= t < 8.0 else min(1.5 * (t if t < 2.0 else t - 6.0), 10.0)  # noqa: E731
    v = fly(Verdict(10.0, 2.5, 10.0, accel_mps2=1.5), 20.0, lambda t: 10.0, held)
    assert v.cruise_speed_mps > 9.0  # what the cruise alone says
    assert v.failure().startswith("slow: took 20.0 s for 106.4 m, more than 14.0 s (at 10 m/s after")
    # without the acceleration only the cruise is judged
    assert fly(Verdict(10.0, 2.5, 10.0), 20.0, lambda t: 10.0, held).failure() is None


def _px4_sih_10(tilt_deg: float, v: Verdict) -> Verdict:
    """100 m asked at 10 m/s: a ramp at 3 m/s^2 to 8.5 m/s, where drag holds it at its tilt (from 1 s on)."""
    t, s, speed = 0.0, 0.0, 0.0
    while s < 100.0:
        v.add(t, s, 20.0, speed, math.radians(tilt_deg) if t > 1.0 else 0.0)
        speed = min(speed + 3.0 * 0.1, 8.5)
        s += speed * 0.1
        t += 0.1
    return v


def test_a_slow_flight_at_the_autopilots_tilt_limit_says_the_vehicle_cannot_fly_faster():
    lim = math.radians(45.0)
    v = _px4_sih_10(44.5, Verdict(20.0, 1.2, 10.0, 4.0, lim))  # within 2 deg of 45
    (reason,) = v.reasons()
    assert reason.startswith("slow: never reached 90%"), reason
    assert "at the autopilot's 45 deg tilt limit for" in reason, reason
    took = v._last[0] - v._first[0]
    assert v.at_tilt_limit_s == pytest.approx(took - 1.0, abs=0.15)  # all but the first second
    assert v.summary()["at_tilt_limit_s"] == v.at_tilt_limit_s
    # the same flight below the limit (30 deg), or with the limit unknown: slow, no such explanation
    for w in (
        _px4_sih_10(30.0, Verdict(20.0, 1.2, 10.0, 4.0, lim)),
        _px4_sih_10(44.5, Verdict(20.0, 1.2, 10.0, 4.0)),
    ):
        (reason,) = w.reasons()
        assert reason.startswith("slow: never reached 90%") and "tilt limit" not in reason, reason
    assert "at_tilt_limit_s" not in Verdict(20.0, 1.2, 10.0, 4.0).summary()


def test_a_flight_fast_enough_at_the_autopilots_tilt_limit_passes_and_names_it():
    # PX4 SIH at 10 m/s: 9.2-9.6 m/s at 45 deg -- at least 90 % of the asked, so flown as asked, but below
    # the real tier's 95 %: the limit is said beside the pass (the final line's "flown at the ...")
    lim = math.radians(45.0)
    t, s, speed, v = 0.0, 0.0, 0.0, Verdict(20.0, 1.2, 10.0, 4.0, lim)
    while s < 100.0:
        v.add(t, s, 20.0, speed, math.radians(44.0) if t > 1.0 else 0.0)
        speed, s, t = min(speed + 4.0 * 0.1, 9.3), s + speed * 0.1, t + 0.1
    assert v.failure() is None and 9.2 < v.cruise_speed_mps < 9.4, v.reasons()
    took = v._last[0] - v._first[0]
    m = re.fullmatch(r"at the autopilot's 45 deg tilt limit for ([\d.]+) of ([\d.]+) s", v.tilt_bound or "")
    assert m, v.tilt_bound
    assert float(m.group(1)) == pytest.approx(took - 1.0, abs=0.15) and float(m.group(2)) == pytest.approx(
        took, abs=0.05
    )
    # below the limit, or with no limit known, nothing to say
    assert Verdict(20.0, 1.2, 10.0, 4.0).tilt_bound is None
    w = Verdict(20.0, 1.2, 10.0, 4.0, lim)
    for k in range(100):
        w.add(0.1 * k, 0.9 * k, 20.0, 9.0, math.radians(40.0))
    assert w.tilt_bound is None


def test_the_autopilots_tilt_limit_from_its_parameter():
    from companion.control.calibration import autopilot_tilt_rad

    assert autopilot_tilt_rad("px4", {"MPC_TILTMAX_AIR": 45.0}) == pytest.approx(math.pi / 4)
    assert autopilot_tilt_rad("ardupilot", {"ANGLE_MAX": 3000.0}) == pytest.approx(math.radians(30.0))
    assert (
        autopilot_tilt_rad("px4", {}) is None and autopilot_tilt_rad("generic", {"ANGLE_MAX": 3000}) is None
    )

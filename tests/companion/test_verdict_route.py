"""companion.verdict on a route (issue 19): judged by its legs -- each one's ideal time from its start speed,
the pipeline's corner slow-down and the turn at its end -- never by one cruise over the whole route.

The routes are seeded random lawnmowers (2-6 lines of 8-40 m, 4-15 m apart, 4-12 m/s, 2-5 m/s^2) and random
polygons (turns of 10-170 deg), flown by a model of what the companion does: the speed held to the asked one
and to what brakes to the corner speed at the leg's end (``companion.pipeline.corner_speed``, the pipeline's
own function), changed at most at the acceleration, stopped at each corner and turned in place at the SITL's
yaw slew (45 deg/s) before the next leg, sampled at 50 Hz."""

from __future__ import annotations

import math
import random

import pytest

from companion.pipeline import CORNER_ACCEL_FRACTION, CORNER_SPEED_MPS, corner_speed
from companion.verdict import (
    LEG_CRUISE_MIN_S,
    SPEED_FRACTION,
    TURN_SETTLE_S,
    TURN_YAW_RATE_RAD_S,
    Verdict,
    corner_s,
    leg_cruise_end_m,
    leg_ideal,
)

RATE_HZ = 50.0
SEEDS = range(24)


def lawnmower(rng: random.Random):
    lines, length, spacing = rng.randint(2, 6), rng.uniform(8.0, 40.0), rng.uniform(4.0, 15.0)
    legs = [(rng.uniform(5.0, 15.0), 0.0)]  # to the first line's start, along it
    for k in range(lines):
        legs.append((length, 0.0 if k % 2 == 0 else math.pi))
        if k + 1 < lines:
            legs.append((spacing, math.pi / 2))
    return legs


def polygon(rng: random.Random):
    h, legs = 0.0, []
    for _ in range(rng.randint(3, 8)):
        legs.append((rng.uniform(6.0, 40.0), h))
        h += math.radians(rng.uniform(10.0, 170.0)) * rng.choice((-1, 1))
    return legs


def route(seed: int):
    rng = random.Random(seed)
    legs = lawnmower(rng) if seed % 2 == 0 else polygon(rng)
    return legs, rng.uniform(4.0, 12.0), rng.uniform(2.0, 5.0)


def fly(legs, v, a, creep=None, hold=None, settle_s=0.3, yaw_rate=TURN_YAW_RATE_RAD_S, flat=None):
    """The route flown as the companion flies it (module docstring) into a new Verdict; ``creep``: {leg index:
    speed(s along the leg) -> a cap on the speed}; ``hold``: {leg index: extra s held at its end's corner};
    ``flat``: a Verdict fed the same samples and never told the legs."""
    verdict = Verdict(10.0, 2.5, v, a)
    t, u, done, dt = 0.0, 0.0, 0.0, 1.0 / RATE_HZ
    for i, (length, heading) in enumerate(legs):
        verdict.leg(length, heading, done, i + 1, len(legs))
        s = 0.0
        while True:
            verdict.add(t, done + s, 10.0, u)
            if flat is not None:
                flat.add(t, done + s, 10.0, u)
            if s >= length:
                break
            ref = min(v, corner_speed(length - s, CORNER_ACCEL_FRACTION * a))
            u = min(u + a * dt, ref) if ref > u else max(u - a * dt, ref)
            if creep and i in creep:  # crept: at most this, at once
                u = min(u, creep[i](s))
            s, t = s + u * dt, t + dt
        done += length
        if i + 1 < len(legs):
            turn = abs(math.remainder(legs[i + 1][1] - heading, math.tau))
            if turn > math.radians(1.0):  # stop, turn in place, settle: no sample meanwhile
                t += u / (CORNER_ACCEL_FRACTION * a) + turn / yaw_rate + settle_s
                u = 0.0
            t += (hold or {}).get(i, 0.0)
    return verdict


def test_the_ideal_of_a_leg_and_a_corner_by_hand():
    # 20 m from rest at 4 m/s^2 to 7 m/s (1.75 s, 6.125 m), braked at 3 m/s^2 to 1.5 m/s (1.833 s, 7.792 m),
    # 6.083 m at 7 m/s between (0.869 s): 4.452 s
    assert CORNER_SPEED_MPS == 1.5 and CORNER_ACCEL_FRACTION == 0.75  # the pipeline's, as the numbers use
    t, peak = leg_ideal(20.0, 0.0, 7.0, 4.0)
    assert t == pytest.approx(1.75 + (20.0 - 6.125 - 7.7917) / 7.0 + 5.5 / 3.0, abs=1e-3) and peak == 7.0
    assert t == pytest.approx(4.452, abs=1e-3)
    # 6 m from rest: up at 4, down at 3 to 1.5 without a hold: vp^2 = (2*4*3*6 + 4*1.5^2) / 7 = 21.857
    t, peak = leg_ideal(6.0, 0.0, 7.0, 4.0)
    assert peak == pytest.approx(math.sqrt(153.0 / 7.0)) and t == pytest.approx(peak / 4 + (peak - 1.5) / 3)
    # too short to get to the corner speed: accelerating all along; without the brake: the single line's
    assert leg_ideal(0.2, 0.0, 7.0, 4.0) == pytest.approx((math.sqrt(1.6) / 4.0, math.sqrt(1.6)))
    assert leg_ideal(20.0, 0.0, 7.0, 4.0, brake=False)[0] == pytest.approx(1.75 + (20.0 - 6.125) / 7.0)
    # a 90 deg corner: the stop from 1.5 m/s at 3 m/s^2, 2 s of turn at 45 deg/s, the settling allowance
    assert corner_s(math.pi / 2, 4.0) == pytest.approx(0.5 + 2.0 + TURN_SETTLE_S) == pytest.approx(3.0)
    assert corner_s(-3 * math.pi / 2, 4.0) == pytest.approx(3.0)  # the shorter way round
    assert corner_s(math.radians(0.5), 4.0) == 0.0  # flown through
    # the cruise is judged to where the corner's slow-down takes the ideal below 90 %: (6.3^2 - 1.5^2) / 6
    assert leg_cruise_end_m(20.0, 7.0, 4.0) == pytest.approx(20.0 - (6.3**2 - 2.25) / 6.0)


@pytest.mark.parametrize("seed", SEEDS)
def test_a_route_flown_at_the_asked_speed_with_stops_at_the_corners_passes(seed):
    legs, v, a = route(seed)
    verdict = fly(legs, v, a)
    assert verdict.failure() is None, (seed, verdict.reasons())
    took = verdict._last[0] - verdict._first[0]
    # the ideal is not a lenient number: the model flies it within 10 % (its turns at the same 45 deg/s,
    # 0.2 s less settling, the samples' discreteness)
    assert 0.9 * verdict.ideal_s < took <= verdict.ideal_s / SPEED_FRACTION, (took, verdict.ideal_s)
    judged = [g for g in verdict.summary()["legs"] if g["cruise_speed_mps"] is not None]
    assert all(g["cruise_speed_mps"] >= SPEED_FRACTION * v for g in judged)
    # and the verdict without its legs (a single line's rules) fails the same flight whenever it stops at a
    # corner: what the companion said of every survey before
    if any(
        abs(math.remainder(b[1] - c[1], math.tau)) > math.radians(1)
        for b, c in zip(legs, legs[1:], strict=False)
    ):
        flat = Verdict(10.0, 2.5, v, a)
        fly(legs, v, a, flat=flat)
        assert flat.failure() is not None and flat.failure().startswith("slow: "), flat.reasons()


def _judged_window(length, v, a) -> float:
    """m the ideal flies at 90 % of ``v`` or more on a leg of ``length`` from rest, before its slow-down."""
    return leg_cruise_end_m(length, v, a) - (SPEED_FRACTION * v) ** 2 / (2 * a)


@pytest.mark.parametrize("seed", SEEDS)
def test_one_leg_crept_at_one_metre_a_second_fails_naming_that_leg(seed):
    legs, v, a = route(seed)
    i = max(range(1, len(legs)), key=lambda k: legs[k][0])  # the longest after the first (from rest)
    verdict = fly(legs, v, a, creep={i: lambda s: 1.0})
    end = leg_cruise_end_m(legs[i][0], v, a)
    name = f"leg {i + 1} of {len(legs)}"
    if _judged_window(legs[i][0], v, a) >= SPEED_FRACTION * v * LEG_CRUISE_MIN_S:
        # long enough to be judged on its own cruise
        assert verdict.failure() == (
            f"slow: {name} ({legs[i][0]:.1f} m) never reached 90% of the asked {v:g} m/s "
            f"before its corner's slow-down at {end:.1f} m"
        )
    else:  # too short for that at this speed and acceleration: judged by the route's time only
        leg = verdict.summary()["legs"][i]
        assert leg["cruise_speed_mps"] is None
        took = verdict._last[0] - verdict._first[0]
        # the creep's cost against the same route flown at speed: 1 m/s over the leg instead of its time
        fast = fly(legs, v, a)
        lost = leg["time_s"] - fast.summary()["legs"][i]["time_s"]
        assert took == pytest.approx(fast._last[0] - fast._first[0] + lost, abs=1e-6)
        if took <= verdict.ideal_s / SPEED_FRACTION:  # a short leg in a long route: within its 10 %
            assert verdict.failure() is None
            return
        assert verdict.failure().startswith("slow: took ") and verdict.failure().endswith(
            f"the most beyond its own on {name}: {leg['time_s']:.1f} s against {leg['ideal_s']:.1f} s"
        ), verdict.failure()
        return
    # up to speed, then crept at 1 m/s from 0.5 m after first reaching 90 % to the corner's slow-down: the
    # leg's own cruise, the distance over the time from first reaching 90 % to there, is below 90 %
    ramp = (SPEED_FRACTION * v) ** 2 / (2 * a) + 0.5
    dip = fly(legs, v, a, creep={i: lambda s: 1.0 if ramp < s < end else math.inf})
    reason = dip.failure()
    assert reason.startswith(f"slow: {name} ({legs[i][0]:.1f} m) cruised "), reason
    cruised = float(reason.split(" cruised ")[1].split(" ")[0])
    # 0.5 m at about 90 % of the asked speed, the rest of the stretch to the slow-down at 1 m/s
    rest = end - ramp
    assert cruised == pytest.approx((rest + 0.5) / (0.5 / (SPEED_FRACTION * v) + rest / 1.0), rel=0.1)
    assert 0 < cruised < SPEED_FRACTION * v


def test_the_family_has_legs_judged_both_ways_and_creeps_that_fail_by_the_time():
    kinds = {"leg": 0, "time fails": 0, "time passes": 0}
    for seed in SEEDS:
        legs, v, a = route(seed)
        i = max(range(1, len(legs)), key=lambda k: legs[k][0])
        if _judged_window(legs[i][0], v, a) >= SPEED_FRACTION * v * LEG_CRUISE_MIN_S:
            kinds["leg"] += 1
        else:
            verdict = fly(legs, v, a, creep={i: lambda s: 1.0})
            kinds["time fails" if verdict.failure() else "time passes"] += 1
    # measured: 13 judged on the leg's cruise, 10 by the route's time (failing), 1 passing -- seed 10: one
    # 9.3 m leg of 12 crept at 1 m/s costs 6.2 s of a 63.7 s route, within 10 % of its 65.7 s ideal (a
    # short leg is too short to be judged on its own cruise: the route's time is its only judge)
    assert kinds["leg"] >= 5 and kinds["time fails"] >= 3, kinds
    print(kinds)


@pytest.mark.parametrize("seed", SEEDS)
def test_a_route_held_twenty_seconds_at_a_corner_fails_naming_the_leg(seed):
    legs, v, a = route(seed)
    k = len(legs) // 2 - 1  # the corner at the end of this leg
    verdict = fly(legs, v, a, hold={k: 20.0})
    reason = verdict.failure()
    took = verdict._last[0] - verdict._first[0]
    head = f"slow: took {took:.1f} s for the route ({len(legs)} legs, "
    assert reason.startswith(head) and f"more than {verdict.ideal_s:.1f} s" in reason, reason
    leg = verdict.summary()["legs"][k]
    assert reason.endswith(
        f"the most beyond its own on leg {k + 1} of {len(legs)}: {leg['time_s']:.1f} s against "
        f"{leg['ideal_s']:.1f} s"
    ), reason
    assert leg["time_s"] - leg["ideal_s"] == pytest.approx(20.0, abs=1.0)
    # the same corner held 1 s is within the allowance
    assert fly(legs, v, a, hold={k: 1.0}).failure() is None


def test_a_leg_not_flown_to_its_end_is_not_judged_on_its_cruise_and_the_time_still_is():
    # a re-engagement ends a leg early: the vehicle crept 3 m of the 30 m leg, then a new leg from there
    v, a = 7.0, 4.0
    verdict = Verdict(10.0, 2.5, v, a)
    verdict.leg(30.0, 0.0, 0.0, 1, 2)
    for k in range(31):
        verdict.add(0.1 * k, 0.1 * k, 10.0, 1.0)
    verdict.leg(27.0, 0.0, 3.0, 1, 1)  # the rest of the line, straight on (no corner)
    t, s, u = 3.1, 3.0, 1.0
    while s < 30.0:
        verdict.add(t, s, 10.0, u)
        u = min(u + a * 0.02, v, corner_speed(30.0 - s, CORNER_ACCEL_FRACTION * a))
        s, t = s + u * 0.02, t + 0.02
    verdict.add(t, s, 10.0, u)
    legs = verdict.summary()["legs"]
    assert legs[0]["cruise_speed_mps"] is None and legs[1]["cruise_speed_mps"] >= SPEED_FRACTION * v
    # its ideal: 3 m from 1 m/s at 4 m/s^2, no corner, no brake (1.0 s); it took 3.1 s to the next leg
    assert legs[0]["ideal_s"] == pytest.approx((math.sqrt(1.0 + 2 * a * 3.0) - 1.0) / a, abs=0.02)
    assert legs[0]["time_s"] == pytest.approx(3.1)
    took = verdict._last[0] - verdict._first[0]
    assert took > verdict.ideal_s / SPEED_FRACTION
    assert verdict.failure().startswith(f"slow: took {took:.1f} s for the route (2 legs, ")
    assert verdict.failure().endswith("on leg 1 of 2: 3.1 s against 1.0 s"), verdict.failure()


def test_a_single_line_is_judged_as_before():
    # no leg given: the single line's rules, texts and summary (test_verdict.py pins them to the digit)
    v = Verdict(10.0, 2.5, 7.0, 4.0)
    for k in range(200):
        v.add(0.05 * k, 0.05 * k * 2.0, 10.0, 2.0)
    assert v.failure() == "slow: never reached 90% of the asked 7 m/s" and v.legs == []
    assert set(v.summary()) == {"floor_m", "below_floor", "high_band_m", "longest_high_s", "cruise_speed_mps"}


def test_legs_need_the_acceleration_and_a_length():
    with pytest.raises(ValueError, match="accel_mps2 is needed"):
        Verdict(10.0, 2.5, 7.0).leg(20.0, 0.0)
    Verdict(10.0, 2.5, None).leg(20.0, 0.0)  # no speed asked: nothing to judge it with
    with pytest.raises(ValueError, match="length must be > 0"):
        Verdict(10.0, 2.5, 7.0, 4.0).leg(0.0, 0.0)

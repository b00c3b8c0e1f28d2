"""The attitude follow check (``companion.safety.follow``) on simulated attitude loops, seeded families.

A vehicle model here is the autopilot's attitude response: a first-order lag of its own time constant on
the target (clipped to its tilt limit), optionally rate-limited (a torque-limited slew), with seeded noise
on the reported attitude. Targets are seeded random families: steps, ramps, cycle-to-cycle chatter, and
runs on the command limit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.safety.follow import FollowCheck

DT = 0.01  # s, the 100 Hz cycle
TAU = 0.2  # s, the check's model
TOL = math.radians(5.0)
WINDOW = 1.0
LIMIT = 0.2  # rad, the companion's command limit (the thesis airframe's)


def targets(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 2) pitch/roll targets: a seeded mix of holds, steps, ramps, chatter and runs on the limit."""
    out = np.zeros((n, 2))
    i = 0
    while i < n:
        k = int(rng.integers(20, 200))
        kind = rng.integers(0, 4)
        a, b = rng.uniform(-LIMIT, LIMIT, 2), rng.uniform(-LIMIT, LIMIT, 2)
        if kind == 0:  # hold / step
            seg = np.tile(a, (k, 1))
        elif kind == 1:  # ramp
            seg = a + (b - a) * np.linspace(0.0, 1.0, k)[:, None]
        elif kind == 2:  # chatter between two targets every cycle (the MPC at its limits)
            seg = np.where((np.arange(k) % 2 == 0)[:, None], a, b)
        else:  # on the limit, in a random direction
            seg = np.tile(np.sign(a) * LIMIT, (k, 1))
        out[i : i + k] = seg[: n - i]
        i += k
    return out


def fly(check: FollowCheck, sent: np.ndarray, tau: float, tilt_limit: float = math.inf,
        slew: float = math.inf, noise: float = 0.0, freeze_at: int | None = None, seed: int = 0):  # fmt: skip
    """Feed ``check`` a vehicle of time constant ``tau`` flying ``sent``; (verdict, cycle index) or None."""
    rng = np.random.default_rng(seed)
    att = np.zeros(2)
    a = 1.0 - math.exp(-DT / tau)
    for i in range(len(sent)):
        rep = att + rng.normal(0.0, noise, 2) if noise else att
        v = check.cycle(i * DT, float(rep[0]), float(rep[1]), 0.0, (float(sent[i, 0]), float(sent[i, 1])))
        if v is not None:
            return v, i
        if freeze_at is not None and i >= freeze_at:
            continue  # the attitude no longer answers
        goal = np.clip(sent[i], -tilt_limit, tilt_limit)
        step = (goal - att) * a
        att = att + np.clip(step, -slew * DT, slew * DT)
    return None


@pytest.mark.parametrize("seed", range(12))
def test_a_vehicle_that_follows_gets_no_verdict_whatever_its_time_constant_within_the_family(seed):
    rng = np.random.default_rng(seed)
    sent = targets(rng, 3000)  # 30 s
    tau = float(rng.uniform(0.5, 2.0)) * TAU  # the real loop 0.1 .. 0.4 s against the model's 0.2 s
    check = FollowCheck(TAU, TOL, WINDOW, LIMIT)
    got = fly(check, sent, tau, noise=math.radians(0.3), seed=seed)
    worst = f"longest run {check.worst_s:.2f} s, {math.degrees(check.worst_error):.1f} deg"
    print(f"seed {seed}: tau {tau:.3f} s; {worst}")
    assert got is None, got[0].text()
    assert check.worst_s < 0.5 * WINDOW


@pytest.mark.parametrize("seed", range(6))
def test_a_frozen_attitude_is_caught_within_the_window_and_a_bit_once_the_controller_is_on_its_limit(seed):
    rng = np.random.default_rng(100 + seed)
    sent = targets(rng, 1000)
    sign = 1.0 if rng.random() < 0.5 else -1.0
    sent[400:] = (sign * LIMIT, 0.0)  # frozen at 2 s; the controller winds onto its limit at 4 s
    sent[200:400] = (-sign * 0.5 * LIMIT, 0.0)  # what the attitude was frozen at, the other way
    check = FollowCheck(TAU, TOL, WINDOW, LIMIT)
    got = fly(check, sent, TAU, freeze_at=399, seed=seed)
    assert got is not None
    v, i = got
    print(f"seed {seed}: verdict {i * DT - 4.0:.2f} s after the limit: {v.text()}")
    # the run begins once the lagged target is a tolerance beyond the frozen attitude (0.2 s)
    assert 4.0 + WINDOW <= i * DT <= 4.0 + WINDOW + 0.3
    assert v.sent_pitch == pytest.approx(sign * LIMIT) and v.error > math.radians(10.0)
    assert (
        "attitude not followed for 1.0 s" in v.text()
        and f"sent pitch {math.degrees(sign * LIMIT):.1f}" in v.text()
    )
    assert fly(check, sent, TAU) is None  # one verdict: then quiet


def test_a_target_beyond_the_autopilots_tilt_limit_flown_at_that_limit_is_followed():
    # the companion allows 0.3 rad, the autopilot 0.2 (its ANGLE_MAX): the vehicle flies 0.2 for 0.3 sent
    sent = np.tile((0.3, 0.0), (500, 1))
    assert fly(FollowCheck(TAU, TOL, WINDOW, 0.3, tilt_limit_rad=0.2), sent, TAU, tilt_limit=0.2) is None
    # without the autopilot's limit known the same flight is an error of 5.7 deg on the limit
    assert fly(FollowCheck(TAU, TOL, WINDOW, 0.3), sent, TAU, tilt_limit=0.2) is not None


def test_a_torque_limited_slew_toward_a_large_step_is_following_only_slower():
    # from -0.6 to +0.6 rad (a large airframe's limit) at 0.5 rad/s: 2.2 s of error beyond the tolerance,
    # shrinking all along: moving toward the target fast enough to close the rest in CLOSING_WINDOWS windows
    lim = 0.6
    sent = np.tile((lim, 0.0), (600, 1))
    check = FollowCheck(TAU, TOL, WINDOW, lim)
    check.cycle(0.0, -lim, 0.0, 0.0, (-lim, 0.0))  # start at -0.6
    rng_att = -lim
    got = None
    for i in range(1, 600):
        got = check.cycle(i * DT, rng_att, 0.0, 0.0, tuple(sent[i]))
        if got is not None:
            break
        rng_att = min(lim, rng_att + 0.5 * DT)
    assert got is None and check.worst_s == 0.0  # never a not-closing cycle
    # the same slew at 0.1 rad/s (12 s) is too slow: judged after the window
    check = FollowCheck(TAU, TOL, WINDOW, lim)
    check.cycle(0.0, -lim, 0.0, 0.0, (-lim, 0.0))
    att, got = -lim, None
    for i in range(1, 600):
        got = check.cycle(i * DT, att, 0.0, 0.0, (lim, 0.0))
        if got is not None:
            break
        att = min(lim, att + 0.1 * DT)
    assert got is not None and got.t - got.since_t == pytest.approx(WINDOW, abs=0.015)


def test_an_offset_the_controller_flies_around_is_not_a_fault():
    # a slow attitude law keeping a trim of -9 deg against ~0 sent (the emulated hexa_spray's airborne
    # start): the target is far from the limit, the controller has authority left
    sent = np.tile((0.0, 0.0), (800, 1))
    check = FollowCheck(TAU, TOL, WINDOW, math.radians(25.0))
    for i in range(800):
        assert check.cycle(i * DT, math.radians(-9.0), 0.0, 0.0, tuple(sent[i])) is None


def test_a_gap_in_the_attitude_stream_starts_the_model_again():
    check = FollowCheck(TAU, TOL, WINDOW, LIMIT)
    for i in range(90):  # 0.9 s of a vehicle short of the limit
        assert check.cycle(i * DT, 0.0, 0.0, 0.0, (LIMIT, 0.0)) is None
    # 0.5 s without an attitude cycle (a stall: the autopilot held), then again: the run starts over
    for i in range(90):
        assert check.cycle(1.4 + i * DT, 0.0, 0.0, 0.0, (LIMIT, 0.0)) is None
    assert check.worst_s < WINDOW


def test_the_target_is_judged_from_the_vehicles_heading():
    # 90 deg off the target's yaw while turning: the pitch sent is flown as roll (the thrust vector first)
    check = FollowCheck(TAU, TOL, WINDOW, LIMIT)
    for i in range(300):
        assert check.cycle(i * DT, 0.0, LIMIT, math.pi / 2, (LIMIT, 0.0)) is None


def test_bad_numbers_are_refused():
    with pytest.raises(ValueError, match="must be > 0"):
        FollowCheck(0.0, TOL, WINDOW, LIMIT)

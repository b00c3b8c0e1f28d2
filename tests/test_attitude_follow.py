"""The attitude follow check flown (``companion.safety.follow``): in-process SITL + companion, lockstep.

A vehicle whose attitude stops answering the targets (``sitl --attitude-fault frozen@T``,
``sitl.autopilot.attfault``) is handed to the autopilot's own hold within a bounded time and holds there;
over the seeded terrain families, on the thesis (planar) and the realistic (6-DOF) airframes, in
attitude mode, the check gives no verdict (its longest not-followed run stays far below its window).
"""

from __future__ import annotations

import math

import pytest

from companion.config import MIN_CLEARANCE_FRACTION
from sitl.terrain.families import FAMILIES
from tools.fly import Scenario
from tools.follow import flight

pytestmark = pytest.mark.loopback

FAULT_AT = 4.0  # s: the attitude freezes (over the step's flat lead-in, before the 5 m face at 50 m)
# s after the fault: the hold has been asked for -- the window (1 s) after the controller has wound onto its
# limit, which takes as long as the frozen attitude still roughly does what it wants (measured 1.16 s thesis
# ArduPilot, 1.25 s thesis PX4, 3.83 s realistic ArduPilot, frozen near the -10 deg it was cruising at)
BOUND_S = 5.0
HOLD_S = 10.0  # s flown on after the hold was asked for (tools.follow.flight's): it must hold


@pytest.mark.parametrize(
    "flavor,preset,physics,hold",
    [
        ("ardupilot", "thesis", "planar", "BRAKE"),
        ("px4", "thesis", "planar", "AUTO.LOITER"),
        ("ardupilot", "realistic", "full", "BRAKE"),
    ],
)
def test_a_frozen_attitude_is_handed_to_the_autopilots_hold_within_a_bounded_time(
    tmp_path, flavor, preset, physics, hold
):
    scn = Scenario(flavor=flavor, preset=preset, physics=physics, mode="attitude", start="airborne",
                   log_messages=False, distance_m=110.0)  # fmt: skip
    r = flight(tmp_path, scn, f"frozen@{FAULT_AT:g}")
    said = [e for e in r["events"] if "attitude not followed" in e]
    print(f"{flavor} {preset}: hold asked {r['failsafe_t'] - FAULT_AT:.2f} s after the fault; {said[0]}")
    assert [(f["kind"], f["phase"]) for f in r["faults"]] == [("attitude", "start")]
    # the one event line names the numbers: the hold, what was sent, what was reported, the error
    assert len(said) == 2 and said[0].startswith(f"failsafe: asking the autopilot for {hold}"), said
    assert "sent pitch" in said[0] and "reported pitch" in said[0] and "error" in said[0]
    assert r["status"].startswith("done: safety hold: attitude not followed"), r["status"]
    assert FAULT_AT + 1.0 <= r["failsafe_t"] <= FAULT_AT + BOUND_S
    # safe: the autopilot's hold took and holds -- no ground contact, stopped, level in height
    assert r["mode"] == hold and not r["crashed"]
    assert r["min_clear"] > MIN_CLEARANCE_FRACTION * scn.clearance_m
    late = [abs(v) for t, v in r["vx_after"] if t > r["failsafe_t"] + HOLD_S - 1.0]
    stop = next(t for t, v in r["vx_after"] if abs(v) < 0.5) - r["failsafe_t"]
    print(f"  stopped (|vx| < 0.5 m/s) {stop:.2f} s after the hold was asked for, at x {r['x']:.1f} m")
    assert max(late) < 0.5 and abs(r["vz"]) < 0.5, (max(late), r["vz"])


FAMILY_CASES = [(fam, preset, physics) for fam in FAMILIES for preset, physics in
                (("thesis", "planar"), ("realistic", "full"))]  # fmt: skip


@pytest.mark.parametrize("family,preset,physics", FAMILY_CASES)
def test_no_false_verdict_over_the_seeded_families(tmp_path, family, preset, physics):
    seed = FAMILY_CASES.index((family, preset, physics)) % 3
    scn = Scenario(terrain=family, seed=seed, preset=preset, physics=physics, mode="attitude",
                   start="airborne", log_messages=False, distance_m=70.0, write_companion_log=False,
                   truth_rate_hz=10.0)  # fmt: skip
    r = flight(tmp_path, scn)
    run_s, err, largest = r["worst"]
    d = math.degrees
    print(f"{family} seed {seed} {preset}: longest not-followed run {run_s:.2f} s ({d(err):.1f} deg); "
          f"largest error of any cycle {d(largest):.1f} deg")  # fmt: skip
    assert r["failsafe_t"] is None and r["status"].startswith("done: holding"), r["status"]
    assert run_s < 0.5  # the window is 1 s

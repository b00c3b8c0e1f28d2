"""tools.reliability: the numbers of one faulted flight, from its truth rows and the companion's topics."""

from __future__ import annotations

import pytest

from tools.fly import Scenario
from tools.reliability import FAULTS, StallScenario, _verdict, analyse, scenarios


def _rows(clearance):
    return [
        {"t": 0.1 * i, "x": 1.0 * i, "clearance": clearance(0.1 * i), "crashed": False} for i in range(201)
    ]


def test_recovery_is_from_the_fault_end_to_nominal_and_back_on_the_plan():
    scn = Scenario(start="airborne", distance_m=250.0, rf_faults="stuck@8+2")
    rows = _rows(lambda t: 45.0 if 9.0 <= t < 11.0 else 40.0)  # 5 m high from 9 s to 11 s
    safety = [
        {"t": 0.0, "state": "nominal"},
        {"t": 8.5, "state": "sensor_lost"},
        {"t": 10.5, "state": "nominal"},
    ]
    r = analyse(scn, rows, {"/safety": safety, "/state": []}, "done: holding in LOITER", 0.0)
    assert r["did"] == "sensor_lost -> nominal"
    assert r["recover_s"] == pytest.approx(
        1.0
    )  # nominal at 10.5 s, on the plan again at 11.0 s; fault end 10 s
    assert r["max_above_plan"] == pytest.approx(5.0) and r["min_clear"] == pytest.approx(40.0)
    assert r["flown_m"] == pytest.approx(200.0) and not r["crashed"] and not r["fly_away"]
    assert _verdict(r) == "FAIL (short: 200 m)"  # 200 of 250 m without a hold


def test_a_hold_is_a_safe_outcome_a_crash_is_not():
    scn = Scenario(start="airborne", distance_m=250.0, rf_faults="dropout@8+10")
    safety = [
        {"t": 0.0, "state": "nominal"},
        {"t": 9.0, "state": "sensor_lost"},
        {"t": 14.0, "state": "terrain_failsafe"},
    ]
    state = [{"t": 14.0, "state": "failsafe"}, {"t": 15.0, "state": "done"}]
    topics = {"/safety": safety, "/state": state}
    r = analyse(scn, _rows(lambda t: 40.0), topics, "done: safety hold: x", 0.0)
    assert r["did"] == "sensor_lost -> terrain_failsafe; asked the autopilot to hold"
    assert r["recover_s"] is None
    assert _verdict(r) == "held"
    crash = analyse(scn, _rows(lambda t: 40.0 - 3.0 * t), topics, "done: x", 0.0)  # into the ground at 13.3 s
    assert crash["crashed"] and _verdict(crash) == "FAIL"


def test_the_matrix_covers_every_fault_mode_flavor_terrain_and_airframe():
    cases = scenarios(
        ["thesis", "realistic"], ["step", "random"], ["attitude", "position"], ["ardupilot", "px4"]
    )
    assert len(cases) == len(FAULTS) * 16
    rf = {s.rf_faults.split("@")[0] for _, s in cases if s.rf_faults}
    assert rf == {spec.split("@")[0] for _, spec in FAULTS if spec and ":" not in spec.split("@")[0]}
    links = {s.link_faults.split("=")[0] for _, s in cases if s.link_faults}
    assert links == {"loss", "latency", "jitter", "reorder", "dup", "garbage", "outage"}
    stalls = sorted({s.stall_s for _, s in cases if isinstance(s, StallScenario)})
    assert stalls == [0.2, 1.0, 5.0]
    assert {s.reboot for _, s in cases if s.reboot} == {"8.0+0.3"}  # the autopilot's watchdog reset
    assert all(s.controller == ("mpc" if s.mode == "attitude" else "position") for _, s in cases)


def test_a_stall_is_timed_from_its_end_to_engaged_and_nominal_again():
    scn = StallScenario(start="airborne", distance_m=250.0, stall_s=1.0)  # 8 s to 9 s
    rows = _rows(lambda t: 42.0 if 9.0 <= t < 10.2 else 40.0)
    safety = [{"t": 0.0, "state": "nominal"}, {"t": 9.0, "state": "nominal"}]
    state = [{"t": 9.0, "state": "stale"}, {"t": 9.6, "state": "engaged"}, {"t": 19.0, "state": "holding"}]
    r = analyse(scn, rows, {"/safety": safety, "/state": state}, "done: holding in LOITER", 0.0)
    assert r["did"] == "companion stale"
    assert r["recover_s"] == pytest.approx(0.6)  # engaged and nominal at 9.6 s, on the plan: fault end 9 s
    link = Scenario(start="airborne", distance_m=250.0, link_faults="loss=0.05,from=8")
    r = analyse(
        link, _rows(lambda t: 40.0), {"/safety": safety, "/state": []}, "done: holding in LOITER", 0.0
    )
    assert r["did"] == "nominal throughout" and r["recover_s"] == "-"  # lasts to the end of the flight


def test_a_px4_reboot_that_falls_is_a_failure_and_the_summary_says_why():
    from tools.reliability import render

    scn = Scenario(start="airborne", distance_m=250.0, flavor="px4", reboot="8")
    topics = {
        "/safety": [{"t": 0.0, "state": "nominal"}],
        "/state": [{"t": 8.5, "state": "waiting_for_pilot"}],
    }
    r = analyse(scn, _rows(lambda t: 40.0 - 3.0 * t), topics, "waiting_for_pilot: left to the autopilot", 0.0)
    r.update(fault="autopilot reboot 0.3 s", preset="thesis", terrain="step", mode="attitude", flavor="px4")
    assert r["crashed"] and _verdict(r) == "FAIL"
    md = render([r], None, None, "python -m tools.reliability", 1.0)
    assert "1 failed" in md and "1 of the failures are PX4 reboots: PX4 has no in-air restore" in md

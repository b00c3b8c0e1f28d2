"""After a link loss the autopilot's own failsafe keeps the vehicle: the companion never takes it back.

PX4, position mode, an airborne start, the link out for 5 s from 3 s in: PX4's offboard loss (COM_OF_LOSS_T
1 s) puts it in its hold (COM_OBL_RC_ACT 5, what the companion advises); 3 s without a heartbeat is a link
loss for the companion. When the link returns the vehicle is in AUTO.LOITER, and the companion (started with
auto take-off, as ``tools.fly`` starts it) stays out: no OFFBOARD request, no take-off.
"""

from __future__ import annotations

import pytest

from tests.test_link_faults import check_safe, faulty_flight

pytestmark = pytest.mark.loopback


def test_after_a_link_loss_the_px4_hold_keeps_the_vehicle(tmp_path):
    r = faulty_flight(tmp_path, "outage=3+5", "position", "px4")
    print(f"px4 outage 5 s: {r['status']}; ends in {r['mode_end']}")
    check_safe(r)
    assert "link lost" in r["events"] and "link regained" in r["events"], r["events"]
    regained = r["events"].index("link regained")
    assert r["mode_end"] == "AUTO.LOITER", r["mode_end"]
    assert r["status"].startswith("waiting_for_pilot") and "never re-taken" in r["status"], r["status"]
    assert "takeoff:" not in r["events"][regained:] and "engaged:" not in r["events"][regained:], r["events"]


def test_a_link_loss_while_the_end_hold_is_asked_for_still_ends_the_mission(tmp_path):
    """The mission flown, BRAKE asked for, and the link out before its heartbeat shows it (the real
    ArduCopter CI flight of 2026-12-22: 240 s "waiting for the pilot" in the BRAKE it had asked for, exit 1):
    when the link returns with the vehicle in the hold asked for, the mission is done, not handed back."""
    clean = faulty_flight(tmp_path / "clean", "outage=200+1", "attitude", "ardupilot", distance_m=30.0)
    assert clean["status"].startswith("done: holding in BRAKE"), clean["status"]
    r = faulty_flight(
        tmp_path / "cut", f"outage={clean['t_end'] - 0.05:.2f}+4", "attitude", "ardupilot", distance_m=30.0
    )
    check_safe(r)
    ev = r["events"]
    assert ev.index("holding: flew 30.0 m of 30 m") < ev.index("link lost") < ev.index("link regained"), ev
    assert r["mode_end"] == "BRAKE", r["mode_end"]
    assert r["status"].startswith("done: holding in BRAKE") and "asked for before the link" in r["status"], ev
    assert r["t_end"] > clean["t_end"] + 3.0, (r["t_end"], clean["t_end"])  # it did wait out the outage

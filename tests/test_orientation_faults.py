"""A rangefinder that reports the wrong orientation, in loopback flights (both modes, both flavors).

The SITL's beam is mounted 45 deg forward; it reports PITCH_270 (straight down: every range looks 1.41 x
too steep) or a 60 deg tilt (0.71 x) for the whole flight (``sitl --rf-fault wrong_orientation@0+999[:60]``).
Reported straight down, the take-off's rays are one vertical line over the same ground point, where the beam's
vertical component must follow the altitude 1:1: the companion measures the ratio, says so, treats the
sensor as lost (hold, then the terrain failsafe hands the vehicle to the autopilot's LOITER) -- never
following the wrong heights. Reported at 60 deg the rays sweep forward over unseen ground: the same ranges
come from a right 60 deg beam over a 13 deg upslope, so the geometry cannot tell and the verdict is
"unknown" -- no hold; the heights it writes are 0.29 x the height above ground too high (it flies higher).
"""

from __future__ import annotations

import re

import pytest

from companion.log.reader import read_json_topic
from tools.fly import Scenario, fly

pytestmark = pytest.mark.loopback

CLEARANCE_M = 20.0
CASES = [("attitude", "ardupilot"), ("position", "px4"), ("attitude", "px4"), ("position", "ardupilot")]


@pytest.mark.parametrize("mode, flavor", CASES)
def test_a_wrong_orientation_is_detected_in_the_take_off_climb_and_handled_as_sensor_loss(
    tmp_path, mode, flavor
):
    ratio = 1.41
    scn = Scenario(
        mode=mode, flavor=flavor, clearance_m=CLEARANCE_M, distance_m=40.0, log_messages=False,
        rf_faults="wrong_orientation@0+999",
    )  # fmt: skip
    r = fly(scn, tmp_path)
    events = [e["text"] for e in read_json_topic(r.companion_log, "/events")]
    said = next((e for e in events if e.startswith("rangefinder misoriented:")), None)
    assert said is not None, events
    measured = float(said.split("changed ")[1].split(" x")[0])
    assert measured == pytest.approx(ratio, abs=0.05), said
    lost = next(e for e in events if "-> sensor_lost" in e)
    assert "rangefinder misoriented" in lost, lost
    # a failsafe ended the mission before its end: not flown, a failure (the exit code 1 of `companion run`)
    assert re.fullmatch(
        r"done: safety hold: terrain_failsafe; not flown: "
        r"safety hold: terrain_failsafe at [\d.]+ m of [\d.]+ m",
        r.status,
    ), (r.status, events[-5:])
    rows = read_json_topic(r.truth_log, "/truth")
    up = [row for row in rows if r.engage_t is not None and row["t"] >= r.engage_t]
    assert up and min(row["alt"] - row["terrain"] for row in up) > CLEARANCE_M - 2.0  # never followed them
    # the loss climbs to the safe 40 m over the highest known terrain (some of it the first wrong heights)
    assert max(row["alt"] - row["terrain"] for row in up) < 40.0 + 10.0
    assert not any(row.get("crashed") for row in rows)


@pytest.mark.parametrize("mode, flavor", CASES[2:])
def test_a_tilted_wrong_orientation_is_unknown_at_take_off_and_holds_nothing(tmp_path, mode, flavor):
    scn = Scenario(
        mode=mode, flavor=flavor, clearance_m=CLEARANCE_M, distance_m=40.0, log_messages=False,
        rf_faults="wrong_orientation@0+999:60",
    )  # fmt: skip
    r = fly(scn, tmp_path)
    events = [e["text"] for e in read_json_topic(r.companion_log, "/events")]
    assert not any("misoriented" in e or "sensor_lost" in e or "failsafe" in e for e in events), events
    assert any(e.startswith("rangefinder orientation unknown:") for e in events), events
    assert r.metrics["completed"] and not r.metrics["ground_contact"], r.metrics
    rows = read_json_topic(r.truth_log, "/truth")
    up = [row["alt"] - row["terrain"] for row in rows if row["t"] >= r.engage_t]
    # its heights are too high, h + (1 - cos 60 / cos 45) (alt - h) = h + 0.29 (alt - h): it climbs above the
    # asked clearance (24.5-25.0 m at the end of these 40 m), never below it
    assert min(up) > CLEARANCE_M - 2.0 and up[-1] > CLEARANCE_M + 3.0

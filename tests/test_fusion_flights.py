"""Two rangefinders fused (issue 20 part 3): a 45 deg beam and a TF03 straight down (``sitl --extra-beam
tf03@0``, the companion's ``[ingest] sensors = "0,1=tf03"``) against either alone, on seeded families with
no flat lead-in; and one beam failing mid-flight (the SITL's fault on the main beam, id 0) dropped by name
while the flight goes on on the other. Numbers: docs/fusion.md (``python -m tools.fusion --flights``)."""

from __future__ import annotations

import dataclasses

import pytest

from companion.log.reader import read_json_topic
from tools.fly import fly
from tools.fusion import map_run, scenarios

FAMILIES = ("slope_takeoff", "hollow", "crest", "wall_takeoff", "dunes")


@pytest.mark.parametrize("family", FAMILIES)
def test_the_fused_map_knows_more_than_either_beam_and_is_as_good_as_the_better(family):
    """Open loop (tools.fusion.map_run), two seeds per family: ahead of the vehicle the fused map knows what
    the 45 deg beam knows (a down beam alone knows nothing there); under it far more than either (the 45 deg
    beam's occlusions behind crests and faces, the down beam's lag behind a nose-down vehicle), and its
    heights there are closer to the truth than the 45 deg beam's and never worse than the worse of the two.
    Measured (seeds 1-3): unknown below 0.013-0.064 fused, 0.053-0.262 (45), 0.245-0.268 (down)."""
    for seed in (1, 2):
        r = map_run(family, seed, distance_m=110.0)
        f, a, d = r["fused"], r["45"], r["down"]
        assert f["healthy"] and a["healthy"] and d["healthy"]
        assert f["unknown_ahead"] <= a["unknown_ahead"] + 0.005, (seed, f, a)
        assert d["unknown_ahead"] > 0.99 and f["unknown_ahead"] < 0.5, (seed, f, d)
        assert f["unknown_below"] < 0.5 * min(a["unknown_below"], d["unknown_below"]), (seed, f, a, d)
        assert f["rms_ahead_m"] <= a["rms_ahead_m"] * 1.02 + 0.005, (seed, f, a)
        assert f["rms_below_m"] <= max(a["rms_below_m"], d["rms_below_m"]) + 0.01, (seed, f, a, d)
        # wall_takeoff: the down beam crossing a drop joins a hit on top and one at the foot (fill_gap_m), so
        # a face's cells hold heights between the two (seed 3: 0.43 m rms alone, 0.40 fused; docs/fusion.md)
        if family != "wall_takeoff":
            assert f["rms_below_m"] < 0.9 * a["rms_below_m"], (seed, f, a)


@pytest.mark.loopback
@pytest.mark.parametrize("family, seed", [("dunes", 1), ("crest", 2)])
def test_a_fused_flight_flies_as_well_as_the_45_deg_beam_alone_without_contact(
    tmp_path, caplog, family, seed
):
    """Closed loop, 50 m: the fused flight's rms clearance error is the 45 deg beam's (the planner reads the
    ground ahead, which only that beam sees; measured within 0.1 %), no contact, no false alarm."""
    scns = {
        k: dataclasses.replace(s, distance_m=50.0) for k, s in scenarios(family, seed).items() if k != "down"
    }
    res = {k: fly(s, tmp_path / k) for k, s in scns.items()}
    a, f = res["45"].metrics, res["fused"].metrics
    for m in (a, f):
        assert m["completed"] and not m["ground_contact"] and not m["crash"], m.get("failure")
    assert f["rms_err"] <= 1.05 * a["rms_err"] + 0.05, (f["rms_err"], a["rms_err"])
    assert f["min_clear"] > f["floor_m"]
    events = [e["text"] for e in read_json_topic(res["fused"].companion_log, "/events")]
    assert not [e for e in events if "dropped" in e or "failsafe" in e or "sensor_lost" in e], events
    assert not [r for r in caplog.records if "error processing" in r.getMessage()]  # no message failed


@pytest.mark.loopback
def test_a_fused_survey_mission_flies_its_legs_over_the_2d_map(caplog):
    """A mission (the 2-D map, leg by leg) with both beams fused: both write the 2-D map through their
    gates; flown to its end without contact, every message handled. (The 6-line survey of
    tests/companion/test_survey_mission.py fused: docs/fusion.md.)"""
    from tools.survey_flight import fly_companion, pattern_for

    f = fly_companion(
        pattern_for(2, 6.0, 12.0, 10.0, 7.0), mode="position", wind="7@270", max_s=60.0, airborne=True,
        extra_beams=("tf03@0",), sensors="0,1=tf03",
    )  # fmt: skip
    t = f.metrics["total"]
    assert f.complete and not f.crashed and f.metrics["legs"] == 4, f.status
    assert not t["ground_contact"] and t["lowest_clearance_m"] > 8.0 and t["clearance_rms_m"] < 0.5, t
    assert not [r for r in caplog.records if "error processing" in r.getMessage()]


@pytest.mark.loopback
@pytest.mark.parametrize("fault", ["dropout@24+200", "stuck@24+200"])
def test_a_beam_failing_mid_flight_is_dropped_and_the_flight_goes_on_on_the_other(tmp_path, caplog, fault):
    """The 45 deg beam (id 0) goes silent (``dropout``: it stops sending) or freezes (``stuck``) 4 s after the
    engagement: the companion names it dropped, keeps the down beam, and flies the distance without contact
    and without a failsafe (slower: a down beam sees nothing ahead)."""
    scn = dataclasses.replace(scenarios("step", 0, 50.0)["fused"], rf_faults=fault)
    r = fly(scn, tmp_path)
    m = r.metrics
    assert not m["ground_contact"] and not m["crash"], m.get("failure")
    assert m["distance_flown_m"] > 49.0, (r.status, m.get("failure"))
    events = [e["text"] for e in read_json_topic(r.companion_log, "/events")]
    kind = "unhealthy" if fault.startswith("dropout") else "stuck"
    assert [e for e in events if e.startswith(f"rangefinder 0 dropped ({kind}") and e.endswith("in use: 1")]
    assert not [e for e in events if "failsafe" in e or "sensor_lost" in e or "rangefinder 1 dropped" in e]
    assert "reboot" not in " ".join(events)
    assert not [r for r in caplog.records if "error processing" in r.getMessage()]

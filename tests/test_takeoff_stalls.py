"""Stalls of the companion during the take-off (in-process SITL + companion, lockstep).

``tests/test_stalls.py`` stalls the companion in cruise and over the edge; here it stalls while the
vehicle climbs from the ground (the companion's auto take-off, 5 m up) and at the moment it switches
from the take-off to terrain following (the first period it is engaged). Meanwhile the SITL flies on
and the reports queue in the link. Required: no ground contact, never above the ceiling, no exception
in the companion's loop, the mission flown to its end, and the stall noticed where the companion was
commanding.

The take-off is the subject, so each flight takes off for real, but to 20 m (not 40) and flies only 20 m
after it; every stall length is flown, the 5 s one (the take-off completes during it) in both modes and
both flavors, the shorter ones once each across the modes and flavors.
"""

from __future__ import annotations

import math

import pytest

from companion.app import Companion
from companion.link.memory import pipe_pair
from companion.log.reader import read_json_topic
from sitl.sim import Simulator
from tools.fly import Scenario, companion_config, sim_config, sim_timeout_s

pytestmark = pytest.mark.loopback

STEP_M = 5.0
DISTANCE_M = 20.0
CLEARANCE_M = 20.0
MODES_FLAVORS = [(m, f) for m in ("attitude", "position") for f in ("ardupilot", "px4")]
CLIMB_CASES = [
    *[(m, f, 5.0) for m, f in MODES_FLAVORS],
    ("attitude", "ardupilot", 0.2),
    ("position", "px4", 0.5),
    ("attitude", "px4", 1.0),
    ("position", "ardupilot", 2.0),
]


def takeoff_stall(
    tmp_path, mode: str, flavor: str, stall_s: float, when: str, clearance_m: float = CLEARANCE_M
) -> dict:
    """``when="climb"``: the stall starts once the vehicle is 5 m up in the take-off; ``"top"``: 2 m below
    the take-off altitude (the take-off completes during the stall); ``"switch"``: the first period the
    companion is engaged."""
    scn = Scenario(
        mode=mode, flavor=flavor, log_messages=False, distance_m=DISTANCE_M, clearance_m=clearance_m
    )
    a, b = pipe_pair()
    truth, clog = tmp_path / "truth.mcap", tmp_path / "c.mcap"
    sim = Simulator(sim_config(scn, "pipe", truth), [a], truth_log_path=str(truth))
    if flavor == "px4":
        sim.autopilot.params["COM_OBL_RC_ACT"] = 5  # offboard loss -> hold (what the companion advises)
    cfg = companion_config(scn, clog)
    comp = Companion(cfg, b, log_path=clog, clock=lambda: sim.t)
    ground = sim.terrain.height(0.0)
    out = {"max_alt": -math.inf, "min_clear": math.inf, "states": set(), "stall": None}
    try:
        while not comp.done and sim.t < sim_timeout_s(scn) + stall_s:
            sim.step_period()
            tr = sim.truth
            out["max_alt"] = max(out["max_alt"], tr.alt - ground)
            if comp.engaged_t is not None:
                out["min_clear"] = min(out["min_clear"], tr.alt - sim.terrain_h)
            if out["stall"] is None:
                up = tr.alt - ground if str(comp.state) == "takeoff" else -1.0
                if (
                    (when == "climb" and up >= 5.0)
                    or (when == "top" and up >= clearance_m - 2.0)
                    or (when == "switch" and comp.engaged_t is not None)
                ):
                    out["stall"] = (sim.t, str(comp.state))
            if out["stall"] is not None and out["stall"][0] <= sim.t < out["stall"][0] + stall_s:
                continue  # stopped; the SITL flies on, the reports queue
            comp.spin_once()
            out["states"].add(str(comp.state))
        out["clearance"] = clearance_m
        out.update(status=comp.status, crashed=sim.crashed, flown=sim.truth.x - comp.mission.x0)
        out.update(errors=comp.counters["errors"], ceiling=cfg.safety.ceiling_m)
    finally:
        comp.close()
        sim.close()
    out["events"] = " | ".join(str(e.get("text")) for e in read_json_topic(clog, "/events"))
    return out


def check(r: dict, stall_s: float) -> None:
    print(f"stall {stall_s} s at {r['stall']}: max alt {r['max_alt']:.2f} m, min clearance after engaging "
          f"{r['min_clear']:.2f} m; {r['status']}")  # fmt: skip
    assert r["stall"] is not None, r["events"]
    c = r["clearance"]
    assert not r["crashed"] and r["min_clear"] > c - STEP_M - 3.0, r["events"]
    assert r["max_alt"] < c + STEP_M + 5.0 < r["ceiling"], r["max_alt"]  # no climb beyond the look-ahead's
    assert r["errors"] == 0, r["events"]
    assert r["status"].startswith("done: holding") and r["flown"] >= DISTANCE_M, (r["status"], r["events"])


@pytest.mark.parametrize("mode, flavor, stall_s", CLIMB_CASES)
def test_a_stall_in_the_take_off_climb_never_flies_away(tmp_path, mode, flavor, stall_s):
    r = takeoff_stall(tmp_path, mode, flavor, stall_s, "climb")
    check(r, stall_s)
    assert r["stall"][1] == "takeoff"


# Found here: the first attitude target after ArduPilot's take-off (the vehicle still climbing) was hover
# - 3 m/s^2 at full tilt; a 5 s stall left it to the autopilot for its whole GUID_TIMEOUT (3 s): it built
# -8.3 m/s and the autopilot's hold arrested it at -11.6 m/s, 21.8 m lower (from 40 m). The bounded
# authority now ramps from hover after every engagement and bounds what a held target can lose by the
# clearance margin (tests/companion/test_held_target.py): the same stall loses nothing.
SWITCH_CASES = [
    *[(m, f, s, CLEARANCE_M) for m, f in MODES_FLAVORS for s in (1.0, 5.0)],
    ("attitude", "ardupilot", 5.0, 40.0),  # the case found, at its 40 m
]


@pytest.mark.parametrize("mode, flavor, stall_s, clearance_m", SWITCH_CASES)
def test_a_stall_as_the_take_off_hands_over_to_terrain_following_is_noticed(
    tmp_path, mode, flavor, stall_s, clearance_m
):
    r = takeoff_stall(tmp_path, mode, flavor, stall_s, "switch", clearance_m)
    check(r, stall_s)
    assert "stale:" in r["events"], r["events"]  # the companion was commanding: it noticed and held
    if mode == "attitude":  # the first target is hover: the held stall costs no height
        assert r["min_clear"] > clearance_m - 1.0, r["min_clear"]


@pytest.mark.parametrize("mode, flavor", MODES_FLAVORS)
def test_a_stall_over_the_end_of_the_take_off_never_flies_away(tmp_path, mode, flavor):
    r = takeoff_stall(tmp_path, mode, flavor, 2.0, "top")
    check(r, 2.0)
    assert r["stall"][1] == "takeoff"

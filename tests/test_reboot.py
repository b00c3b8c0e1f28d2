"""An autopilot reboot mid-flight (``sitl --reboot-at``), flown by the companion in-process in lockstep.

Airborne start over the step, 40 m at 10 m/s, message log off, the autopilot reset 2 s in for a watchdog
reset's 0.3 s. The SITL streams only what it is asked for (ArduCopter's ``--streams-until-asked``), on the
new boot too: a companion that did not redo its set-up would get no data. ArduPilot comes back armed in
GUIDED and the companion re-engages on the new boot's data; PX4 comes back disarmed and the companion leaves
it to the autopilot (never arms or takes off again by itself).
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from companion.app import Companion
from companion.config import MIN_CLEARANCE_FRACTION
from companion.link.memory import pipe_pair
from companion.log.reader import read_json_topic
from sitl.sim import Simulator
from tools.fly import Scenario, companion_config, sim_config, sim_timeout_s

pytestmark = pytest.mark.loopback

STEP_M = 5.0
REBOOT_AT = 2.0
DISTANCE_M = 40.0


def reboot_flight(tmp_path, mode: str, flavor: str, preset: str = "thesis", at: float = REBOOT_AT) -> dict:
    scn = Scenario(mode=mode, flavor=flavor, start="airborne", log_messages=False, distance_m=DISTANCE_M,
                   reboot=f"{at:g}", preset=preset)  # fmt: skip
    truth, clog = tmp_path / "truth.mcap", tmp_path / "c.mcap"
    a, b = pipe_pair()
    conf = dataclasses.replace(sim_config(scn, "pipe", truth), streams_until_asked=True)
    sim = Simulator(conf, [a], truth_log_path=str(truth))
    cfg = companion_config(scn, clog)
    comp = Companion(cfg, b, log_path=clog, clock=lambda: sim.t)
    out = {"max_alt": -math.inf, "min_clear": math.inf, "ceiling": cfg.safety.ceiling_m, "rearmed": False}
    origin = sim.terrain.height(0.0)
    try:
        while not comp.done and sim.t < sim_timeout_s(scn) and not sim.crashed:
            sim.step_period()
            comp.spin_once()
            tr = sim.truth
            out["max_alt"] = max(out["max_alt"], tr.alt - origin)
            out["min_clear"] = min(out["min_clear"], tr.alt - sim.terrain_h)
            if sim.t > at + 0.5 and sim.autopilot.armed:
                out["armed_after"] = True
        out.update(status=comp.status, crashed=sim.crashed, errors=comp.counters["errors"])
        out.update(reboots=sim.stats["reboots"], flown=sim.truth.x, mode_end=sim.mode_name)
    finally:
        comp.close()
        sim.close()
    out["faults"] = read_json_topic(truth, "/faults")
    out["events"] = " | ".join(str(e.get("text")) for e in read_json_topic(clog, "/events"))
    return out


def check_logged(r: dict) -> None:
    assert r["reboots"] == 1 and [f["phase"] for f in r["faults"]] == ["start", "end"], r["faults"]
    # seen by the clock going back, or (streams asked for again too late for that) by the streams stopping
    seen = "autopilot reboot: " in r["events"] or "autopilot restart: " in r["events"]
    assert seen and "autopilot rebooted: re-initialising" in r["events"], r["events"]
    assert r["errors"] == 0, r["events"]


# attitude-thesis was xfail (issue 18): after the reset the flavor held pitch +5.3 deg against the -11.5 deg
# sent and the vehicle flew backwards (-24 m/s, 254 m). The new boot's attitude loop kept the error it
# booted with (the thesis law's derivative form); it now starts from the rate it finds
# (sitl.autopilot.control.AttitudeController.boot), and the companion's follow check is the net for an
# autopilot that still does not follow (the last test below).
@pytest.mark.parametrize(
    "mode,preset",
    [
        ("attitude", "thesis"),
        ("position", "thesis"),
        ("attitude", "realistic"),
    ],
)
def test_ardupilot_reboots_armed_in_guided_and_the_companion_re_engages_on_the_new_boot(
    tmp_path, mode, preset
):
    # realistic: the unpowered 0.3 s leaves the quad pitched over (-1.2 rad, tumbling at 4 rad/s); the
    # autopilot's angle stiffness (angle_p_per_s) levels it -- without it the attitude law kept the offset
    # and the vehicle flew on upside down into the ground
    r = reboot_flight(tmp_path, mode, "ardupilot", preset)
    print(f"{mode} {preset} ardupilot reboot: min clearance {r['min_clear']:.2f} m; {r['status']}")
    check_logged(r)
    # never below the floor (MIN_CLEARANCE_FRACTION x 40 m): the unpowered 0.3 s and the hand-back cost
    # 8.05 m with the default envelope planner (its plan dips 1 m before it climbs to the step)
    assert not r["crashed"] and r["min_clear"] > MIN_CLEARANCE_FRACTION * 40.0, r["events"]
    assert r["max_alt"] < r["ceiling"]
    # re-engaged only after the new boot's heartbeat, on its streams (asked for again), and finished
    rebooted = r["events"].index("autopilot rebooted")
    assert "engaged: already flying in GUIDED" in r["events"][rebooted:], r["events"]
    assert r["status"].startswith("done: holding") and r["flown"] > DISTANCE_M, r["status"]


def test_a_new_boot_that_does_not_follow_the_attitude_is_handed_to_its_own_hold(tmp_path, monkeypatch):
    # the flavor's boot as it was before the fix: the attitude loop starts from nothing and keeps the error
    # the reset left (+5.3 deg held against the -11.5 deg sent); the companion's follow check sees it
    from sitl.autopilot.control import AttitudeController

    monkeypatch.setattr(AttitudeController, "boot", lambda self, rate: self.reset())
    r = reboot_flight(tmp_path, "attitude", "ardupilot", "thesis")
    print(f"attitude thesis ardupilot reboot, old boot: {r['status']}; flown {r['flown']:.1f} m")
    check_logged(r)
    said = [e for e in r["events"].split(" | ") if "attitude not followed" in e]
    assert said and said[0].startswith("failsafe: asking the autopilot for BRAKE"), r["events"]
    assert r["status"].startswith("done: safety hold: attitude not followed"), r["status"]
    assert "reported pitch 5.3" in r["status"] and "sent pitch -11.5" in r["status"]
    # held where it was, not 254 m backwards: the flight stops on the 40 m line's far side, no contact
    assert r["mode_end"] == "BRAKE" and not r["crashed"] and 40.0 < r["flown"] < 60.0
    assert r["min_clear"] > MIN_CLEARANCE_FRACTION * 40.0


@pytest.mark.parametrize("mode", ["attitude", "position"])
def test_px4_reboots_disarmed_and_the_companion_leaves_it_to_the_autopilot(tmp_path, mode):
    r = reboot_flight(tmp_path, mode, "px4")
    print(f"{mode} px4 reboot: {r['status']}; crashed {r['crashed']}")
    check_logged(r)
    assert r["status"].startswith("waiting_for_pilot") and "never re-taken" in r["status"], r["status"]
    assert "armed_after" not in r  # the companion never armed the new boot
    # nor engaged on what it knew of the old boot (armed in OFFBOARD) before the new boot's heartbeat
    assert "engaged:" not in r["events"][r["events"].index("autopilot rebooted") :], r["events"]
    assert r["max_alt"] < r["ceiling"]
    # PX4 restores no armed state after a reset: nobody drives the motors and the vehicle falls (no
    # companion action could catch it without a forced in-air arm; see docs/mavlink.md)
    assert r["crashed"] and r["mode_end"] == "POSCTL"

"""Link faults between the autopilot and the companion (``sitl.linkfaults``), in-process in lockstep.

Both directions of the link pass through the same faults (one seeded random stream per direction;
the garbage-burst flight: the companion's input only): loss, latency and jitter, reordering,
duplication, garbage bursts and full outages (0.5-30 s). Every flight is an airborne start over the
step terrain (its face at 50 m), 70 m at 10 m/s (30 m where the set-up or the seed is the subject), the
message log off. Required of
each: no ground contact, never above the companion's ceiling, no exception caught in the companion's
loop (its ``errors`` counter), the companion either finishes the mission or hands the vehicle to the
autopilot's own hold/return, and every fault injected is in the truth log's ``/link_faults`` topic and
the companion's reaction in its ``/events``.
"""

from __future__ import annotations

import dataclasses
import math
import re

import pytest

from companion.app import Companion
from companion.link.memory import pipe_pair
from companion.log.reader import read_json_topic
from sitl.linkfaults import TOPIC, LinkFaultError, LinkFaults, inject
from sitl.sim import Simulator
from tools.fly import (
    Scenario,
    ScenarioError,
    companion_config,
    inject_link_faults,
    sim_config,
    sim_timeout_s,
    validate,
)

pytestmark = pytest.mark.loopback

STEP_M = 5.0  # the step terrain's face
MODES = ["attitude", "position"]
FLAVORS = ["ardupilot", "px4"]
LOSSY = "loss=0.1,latency=0.03,jitter=0.02,reorder=0.05,dup=0.05,garbage=0.02,from=1"  # after the set-up
HANDED_BACK = ("waiting_for_pilot", "holding", "failsafe")  # the autopilot flies its own hold/return


def faulty_flight(
    tmp_path, spec: str, mode="attitude", flavor="ardupilot", seed=0, px4_hold=True, udp=None,
    distance_m=70.0, stop_s=None, uplink=True,
):  # fmt: skip
    """Fly ``spec``'s faults; ``udp=(sitl_link, companion_link)`` flies over real UDP sockets instead of
    the pipe (both ends in this process, stepped in lockstep). ``stop_s``: end the flight at this
    simulated time even if the companion is not done (a hold that holds has shown what it shows).
    ``uplink=False``: the faults on the companion's input only."""
    # the truth log at 10 Hz: only its /link_faults rows are read (clearance comes from sim.truth each period)
    scn = Scenario(mode=mode, flavor=flavor, start="airborne", log_messages=False, distance_m=distance_m,
                   link_faults=spec, seed=seed, truth_rate_hz=10.0)  # fmt: skip
    truth = tmp_path / f"truth-{seed}.mcap"
    a, b = udp if udp is not None else pipe_pair()
    sim = Simulator(sim_config(scn, "pipe", truth), [a], truth_log_path=str(truth))
    if flavor == "px4" and px4_hold:
        sim.autopilot.params["COM_OBL_RC_ACT"] = 5  # offboard loss -> hold (what the companion advises)
    clock = lambda: sim.t  # noqa: E731
    ends = inject_link_faults(scn, sim, a, b, clock)
    if not uplink:
        ends[0].detach()
        ends = ends[1:]
    cfg = companion_config(scn, tmp_path / f"c-{seed}.mcap")
    comp = Companion(cfg, b, log_path=tmp_path / f"c-{seed}.mcap", clock=clock)
    out = {"max_alt": -math.inf, "min_clear": math.inf, "states": set(), "ceiling": cfg.safety.ceiling_m}
    origin = sim.terrain.height(0.0)
    try:
        end_s = sim_timeout_s(scn) if stop_s is None else min(stop_s, sim_timeout_s(scn))
        while not comp.done and sim.t < end_s:
            sim.step_period()
            comp.spin_once()
            tr = sim.truth
            out["max_alt"] = max(out["max_alt"], tr.alt - origin)
            out["min_clear"] = min(out["min_clear"], tr.alt - sim.terrain_h)
            out["states"].add(str(comp.state))
        out.update(status=comp.status, crashed=sim.crashed, flown=sim.truth.x - comp.mission.x0)
        out.update(
            errors=comp.counters["errors"], mode_end=sim.mode_name, engaged_t=comp.engaged_t, t_end=sim.t
        )
        out["counts"] = {e.direction: dict(e.counts) for e in ends}
        out["accepted"] = dict(comp.pipeline.ingest.accepted)  # telemetry the companion decoded and used
    finally:
        comp.close()
        sim.close()
    out["fault_rows"] = read_json_topic(truth, TOPIC)
    out["events"] = " | ".join(
        str(e.get("text")) for e in read_json_topic(tmp_path / f"c-{seed}.mcap", "/events")
    )
    return out


def check_safe(r: dict) -> None:
    assert not r["crashed"] and r["min_clear"] > 40.0 - STEP_M - 3.0, r["events"]
    assert r["max_alt"] < r["ceiling"], r["max_alt"]
    assert r["errors"] == 0, r["events"]
    injected = sum(n for c in r["counts"].values() for k, n in c.items() if k != "datagrams")
    assert injected > 0 and len(r["fault_rows"]) == injected  # every fault is in the truth log


def finished_or_handed_back(r: dict) -> bool:
    done = r["status"].startswith("done: holding") or r["status"].startswith("holding") and r["flown"] >= 70.0
    return done or r["status"].split(":")[0] in HANDED_BACK


@pytest.mark.parametrize("flavor", FLAVORS)
@pytest.mark.parametrize("mode", MODES)
def test_a_lossy_jittery_link_with_garbage_still_flies_the_mission(tmp_path, mode, flavor):
    r = faulty_flight(tmp_path, LOSSY, mode, flavor)
    print(f"{mode} {flavor} lossy: {r['counts']}; min clearance {r['min_clear']:.2f} m; {r['status']}")
    check_safe(r)
    for d in ("uplink", "downlink"):  # each fault hit both directions
        assert {"loss", "delay", "reorder", "duplicate", "garbage"} <= set(r["counts"][d]), r["counts"]
    assert r["counts"]["downlink"]["loss"] / r["counts"]["downlink"]["datagrams"] == pytest.approx(
        0.1, abs=0.04
    )
    assert r["status"].startswith("done: holding") and r["flown"] >= 70.0, r["status"]
    assert "stale:" not in r["events"]  # 30-50 ms of latency and jitter: the data is fresh


@pytest.mark.parametrize("outage_s", [0.5, 2.0, 30.0])
@pytest.mark.parametrize("flavor", FLAVORS)
@pytest.mark.parametrize("mode", MODES)
def test_an_outage_is_noticed_and_the_companion_recovers_or_hands_back(tmp_path, mode, flavor, outage_s):
    r = faulty_flight(tmp_path, f"outage=3+{outage_s}", mode, flavor)
    print(f"{mode} {flavor} outage {outage_s} s: {r['states']}; {r['status']}; ends in {r['mode_end']}")
    check_safe(r)
    assert r["counts"]["downlink"]["outage"] == pytest.approx(outage_s * 100, abs=2)  # 100 Hz periods
    # the reaction is in the companion's log: stale data (its cycles stopped) and, past 3 s, link loss
    assert "stale:" in r["events"] or "link lost" in r["events"], r["events"]
    if outage_s >= 3.0:
        assert "link lost" in r["events"] and "link regained" in r["events"], r["events"]
    assert finished_or_handed_back(r), (r["status"], r["events"])


def test_the_same_seed_injects_the_same_faults_and_flies_the_same_flight(tmp_path):
    r1, r2 = (
        faulty_flight(tmp_path / str(i), LOSSY, seed=7, distance_m=30.0)
        for i in range(2)
        if (tmp_path / str(i)).mkdir() or 1
    )
    r3 = faulty_flight(tmp_path, LOSSY, seed=8, distance_m=30.0)
    assert r1["counts"] == r2["counts"] and r1["fault_rows"] == r2["fault_rows"]
    assert r1["min_clear"] == r2["min_clear"] and r1["max_alt"] == r2["max_alt"]
    assert r3["counts"] != r1["counts"]


def test_a_constant_latency_beyond_the_stale_bound_is_seen_as_stale_and_held(tmp_path):
    # 0.2 s each way (+ up to 50 ms of jitter): every state is that old when it arrives, though the states
    # arrive as regularly as on a fast link. The TIMESYNC round trip (0.4-0.5 s) measures it: stale, the
    # autopilot's hold, and no re-engaging on data that never gets fresh
    r = faulty_flight(tmp_path, "latency=0.2,jitter=0.05", stop_s=8.0)
    check_safe(r)
    ages = [float(a) for a in re.findall(r"stale: newest state ([0-9.]+) s old", r["events"])]
    assert len(ages) == 1 and 0.2 <= ages[0] <= 0.26, r["events"]
    # BRAKE: the emulated RC's throttle is at minimum, so its LOITER would descend (companion.handover)
    assert r["mode_end"] == "BRAKE" and r["status"].startswith("stale:") and "re-engaged" not in r["events"]
    assert r["max_alt"] - 40.0 < STEP_M + 5.0


def test_a_lossy_link_from_the_start_does_not_abort_the_set_up(tmp_path):
    r = faulty_flight(tmp_path, LOSSY.replace(",from=1", ""), distance_m=30.0)
    check_safe(r)
    assert r["engaged_t"] is not None and r["status"].startswith("done: holding"), r["status"]


def test_a_px4_offboard_loss_that_returns_home_is_handed_back(tmp_path):
    # PX4's default offboard-loss action here is Return: after a 2 s outage the vehicle is in AUTO.RTL
    # and the companion hands it back rather than fight the autopilot's failsafe
    r = faulty_flight(tmp_path, "outage=3+2", "position", "px4", px4_hold=False, stop_s=10.0)
    check_safe(r)
    assert r["mode_end"] == "AUTO.RTL" and r["status"].startswith("waiting_for_pilot"), r["status"]


def test_link_faults_over_udp_sockets(tmp_path):
    from pymavlink import mavutil

    from sitl.links import open_link
    from tools.fly import free_udp_port

    port = free_udp_port()
    comp_link = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=191)
    sitl_link = open_link(f"udpout:127.0.0.1:{port}")
    r = faulty_flight(tmp_path, LOSSY, "attitude", "ardupilot", udp=(sitl_link, comp_link))
    check_safe(r)
    assert r["counts"]["downlink"]["datagrams"] > 500 and r["counts"]["uplink"]["loss"] > 10, r["counts"]
    assert r["status"].startswith("done: holding") and r["flown"] >= 70.0, r["status"]
    assert "stale:" not in r["events"]  # a UDP loopback with 30-50 ms of latency: fresh


def test_garbage_bursts_do_not_starve_the_companion_of_its_telemetry(tmp_path):
    # 20 garbage datagrams before every datagram to the companion (the SITL sends one per 10 ms period,
    # its ATTITUDE, LOCAL_POSITION_NED and DISTANCE_SENSOR). Parsed as a stream (pymavlink's parser
    # carrying a frame across datagrams) 35 % of the ATTITUDE and 50 % of the LOCAL_POSITION_NED got
    # through; each datagram parsed on its own, all but the set-up's first few do, over the step
    r = faulty_flight(tmp_path, "garbage=1,garbage_n=20,from=1", distance_m=60.0, uplink=False)
    check_safe(r)
    down = r["counts"]["downlink"]
    assert down["garbage"] % 20 == 0 and down["garbage"] >= 20 * (down["datagrams"] - 150)  # from 1 s on
    streams = ("ATTITUDE", "LOCAL_POSITION_NED", "DISTANCE_SENSOR")
    assert min(r["accepted"].get(k, 0) for k in streams) >= 0.95 * down["datagrams"], r["accepted"]
    assert r["status"].startswith("done: holding") and r["flown"] >= 60.0, r["status"]
    assert "stale:" not in r["events"] and "sensor" not in r["events"], r["events"]


# ------------------------------------------------------------------ the fault layer itself, exactly


def _through(spec: str, n: int = 10, steps: int = 1, seed: int = 0):
    """Send datagrams 0..n-1 from a to b, one per 0.01 s, through ``spec``; what b reads, per step."""
    a, b = pipe_pair()
    now = [0.0]
    end = inject(b, LinkFaults.parse(spec, seed), lambda: now[0], "downlink")
    got = []
    for i in range(n + steps):
        if i < n:
            a.write(bytes([i]))
        while (d := b.recv()) != b"":
            got.append((round(now[0], 2), d[0] if len(d) == 1 else d))
        now[0] += 0.01
    return got, end.counts


def test_the_fault_layer_loses_duplicates_reorders_and_delays_exactly():
    assert _through("loss=1")[0] == [] and _through("loss=1")[1]["loss"] == 10
    assert [d for _, d in _through("dup=1", 3)[0]] == [0, 0, 1, 1, 2, 2]
    assert [d for _, d in _through("reorder=1", 4)[0]] == [1, 0, 3, 2]
    assert _through("latency=0.05", 2, steps=10)[0] == [(0.05, 0), (0.06, 1)]
    got, counts = _through("outage=0.02+0.03", 8)
    assert [d for _, d in got] == [0, 1, 5, 6, 7] and counts["outage"] == 3
    assert [d for _, d in _through("loss=1,from=0.02", 4)[0]] == [0, 1]  # faults only from 0.02 s on
    got, counts = _through("garbage=1,garbage_bytes=8", 3)
    assert counts["garbage"] == 3 and len(got) == 6 and [d for _, d in got[1::2]] == [0, 1, 2]  # burst first


@pytest.mark.parametrize(
    "spec, word",
    [("loss=2", "loss"), ("wobble=1", "wobble"), ("latency=x", "latency"), ("outage=3+0", "outage"),
     ("garbage_bytes=0", "garbage_bytes"), ("garbage_n=0", "garbage_n")],
)  # fmt: skip
def test_a_bad_fault_spec_is_one_clear_error(spec, word):
    with pytest.raises(LinkFaultError, match=word):
        LinkFaults.parse(spec)
    with pytest.raises(ScenarioError, match=word):
        validate(dataclasses.replace(Scenario(), link_faults=spec))


def test_fly_records_the_faults_in_its_result(tmp_path):
    from tools.fly import fly

    scn = Scenario(
        start="airborne", log_messages=False, distance_m=30.0, link_faults="loss=0.05,dup=0.05,from=1"
    )
    r = fly(scn, out_dir=tmp_path, until="holding")
    assert r.failure is None
    assert (
        r.extra["link_faults"]["downlink"]["loss"] > 0 and r.extra["link_faults"]["uplink"]["duplicate"] > 0
    )


def test_the_relay_between_two_processes_applies_the_faults_both_ways():
    # sitl.linkfaults.Relay: what fly(transport="udp") puts between the sitl and companion processes
    import socket
    import time

    from sitl.linkfaults import Relay
    from tools.fly import free_udp_port

    comp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    comp.bind(("127.0.0.1", 0))
    comp.settimeout(2.0)
    ap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ap.settimeout(2.0)
    port = free_udp_port()
    relay = Relay(port, comp.getsockname()[1], LinkFaults.parse("dup=1")).start()
    try:
        ap.sendto(b"state", ("127.0.0.1", port))
        got = [comp.recvfrom(100) for _ in range(2)]  # duplicated on the way down
        assert [d for d, _ in got] == [b"state", b"state"]
        comp.sendto(b"answer", got[0][1])  # the companion answers the relay's address
        assert [ap.recvfrom(100)[0] for _ in range(2)] == [b"answer", b"answer"]
        deadline = time.monotonic() + 2.0
        while relay.counts["uplink"].get("duplicate", 0) < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert relay.counts["downlink"]["duplicate"] == 1 and relay.counts["uplink"]["duplicate"] == 1
    finally:
        relay.stop()
        comp.close()
        ap.close()

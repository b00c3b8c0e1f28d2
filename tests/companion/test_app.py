"""The companion app against a scripted autopilot over the in-memory MAVLink pipe (real bytes)."""

import pytest

from companion.app import Companion
from companion.config import load_config
from companion.link.memory import pipe_pair
from tests.companion.scripted import ScriptedAutopilot


def make(flavor="ardupilot", log_path=None, ap_kw=None, **ov):
    sections = {"planner": {"name": "gaussian"}, "link": {"sysid": 1}}  # the scripted autopilot's
    # the scripted vehicle stays level whatever attitude it is sent: the follow check (companion.safety.
    # follow) would rightly find that it does not follow; the mode logic tested here is not that check's
    sections["safety"] = {"follow_check": False}
    for key, value in ov.items():
        section, k = key.split("__")
        sections.setdefault(section, {})[k] = value
    a, b = pipe_pair()
    ap = ScriptedAutopilot(a, flavor=flavor, terrain=lambda x: 5.0 if x > 30 else 0.0, **(ap_kw or {}))
    # the companion's own clock advances with the script (fly()), not with the wall: a loaded machine
    # would otherwise make a scripted 10 ms look like a stall (its stale-data rule)
    ap.wall = [0.0]
    comp = Companion(load_config(None, sections), b, log_path=log_path, clock=lambda: ap.wall[0])
    return ap, comp


def fly(ap, comp, seconds, until=None):
    for _ in range(int(round(seconds / 0.01))):
        ap.step(0.01)
        ap.wall[0] += 0.01
        comp.spin_once()
        if comp.done or (until is not None and until()):
            break


def sent(ap, kind):
    return [m for m in ap.received if m.get_type() == kind]


def commands(ap):
    return [m.command for m in sent(ap, "COMMAND_LONG")]


def test_waits_for_the_autopilot_heartbeat_then_requests_streams():
    ap, comp = make()
    comp.spin_once()
    assert comp.state == "waiting_autopilot" and comp.link.flavor is None
    fly(ap, comp, 0.5)
    assert comp.link.flavor.value == "ardupilot"
    # ATTITUDE (30), LOCAL_POSITION_NED (32), DISTANCE_SENSOR (132) at 100 Hz = 10 ms
    assert {k: round(v, 6) for k, v in ap.intervals.items() if k in (30, 32, 132)} == {
        30: 0.01,
        32: 0.01,
        132: 0.01,
    }
    assert comp.state == "waiting_for_pilot"
    comp.close()


def test_never_arms_or_takes_off_without_auto_takeoff():
    ap, comp = make()
    fly(ap, comp, 10.0)
    assert comp.state == "waiting_for_pilot"
    cmds = commands(ap)
    assert 400 not in cmds and 22 not in cmds and 176 not in cmds  # ARM, TAKEOFF, SET_MODE never sent
    assert not ap.armed and ap.alt == 0.0
    assert not sent(ap, "SET_POSITION_TARGET_LOCAL_NED")  # ArduPilot: nothing streamed while waiting
    comp.close()


def test_engages_when_the_pilot_has_it_guided_armed_in_the_air_and_hands_back():
    ap, comp = make(ap_kw={"alt": 40.0, "mode": "LOITER", "armed": True})
    fly(ap, comp, 2.0)
    assert comp.state == "waiting_for_pilot" and not sent(ap, "SET_POSITION_TARGET_LOCAL_NED")
    ap.mode = "GUIDED"  # the pilot switches
    fly(ap, comp, 3.0)
    assert comp.state == "engaged"
    sps = sent(ap, "SET_POSITION_TARGET_LOCAL_NED")
    assert sps and all(m.type_mask == 0x09C0 and m.coordinate_frame == 1 for m in sps)
    assert sps[-1].z == pytest.approx(-40.0, abs=3.0) and sps[-1].vx == pytest.approx(10.0, abs=0.5)
    # one answer per LOCAL_POSITION_NED once streaming (the SITL's lockstep relies on it)
    n0 = len(sps)
    fly(ap, comp, 0.5)
    assert len(sent(ap, "SET_POSITION_TARGET_LOCAL_NED")) - n0 == 50
    assert ap.x > 10.0  # it flies forward
    ap.mode = "LOITER"  # the pilot takes over
    fly(ap, comp, 1.2)
    n1 = len(sent(ap, "SET_POSITION_TARGET_LOCAL_NED"))
    fly(ap, comp, 1.0)
    assert comp.state == "waiting_for_pilot" and "handing back" in comp.status
    assert len(sent(ap, "SET_POSITION_TARGET_LOCAL_NED")) == n1  # stopped sending
    texts = "".join(m.text for m in sent(ap, "STATUSTEXT"))  # 50-character chunks
    assert "engaged" in texts and "handing back" in texts
    comp.close()


# ArduPilot: BRAKE, no RC_CHANNELS from this autopilot (no pilot known: its LOITER could descend)
@pytest.mark.parametrize("flavor,hold", [("ardupilot", "BRAKE"), ("px4", "AUTO.LOITER")])
def test_auto_takeoff_flies_the_distance_then_holds(flavor, hold):
    ap, comp = make(flavor, mission__auto_takeoff=True, mission__distance_m=50.0, mission__clearance_m=20.0)
    fly(ap, comp, 30.0)
    assert comp.done and comp.state == "done", comp.status
    assert ap.mode == hold and ap.armed
    assert 50.0 <= ap.x - comp.mission.x0 <= 56.0  # the distance, plus braking from 10 m/s in LOITER
    assert ap.alt == pytest.approx(25.0, abs=2.0)  # 20 m above the 5 m step
    if flavor == "px4":
        # OFFBOARD requested only after streaming setpoints, and no NAV_TAKEOFF (the stream lifts it)
        i_mode = next(
            i for i, m in enumerate(ap.received) if m.get_type() == "COMMAND_LONG" and m.command == 176
        )
        before = [m for m in ap.received[:i_mode] if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
        assert len(before) >= 50 and all(m.type_mask == 0x09C0 for m in before)
        assert 22 not in commands(ap)
    else:
        assert 22 in commands(ap)
    m = comp.metrics()
    assert m["cycle_ms"]["n"] > 100 and m["companion"].get("errors", 0) == 0
    comp.close()


def test_attitude_mode_on_ardupilot_sets_guid_options_first():
    ap, comp = make(controller__name="pid", ap_kw={"alt": 40.0, "mode": "GUIDED", "armed": True})
    fly(ap, comp, 3.0)
    assert ap.params["GUID_OPTIONS"] == 8.0
    assert comp.state == "engaged"
    att = sent(ap, "SET_ATTITUDE_TARGET")
    assert att and all(m.type_mask == 7 and 0.0 <= m.thrust <= 1.0 for m in att)
    first_set = next(i for i, m in enumerate(ap.received) if m.get_type() == "PARAM_SET")
    first_att = next(i for i, m in enumerate(ap.received) if m.get_type() == "SET_ATTITUDE_TARGET")
    assert first_set < first_att
    comp.close()


def test_attitude_mode_refused_when_guid_options_cannot_be_set():
    ap, comp = make(
        controller__name="pid",
        ap_kw={"alt": 40.0, "mode": "GUIDED", "armed": True, "guid_options_settable": False},
    )
    fly(ap, comp, 3.0)
    assert comp.done and comp.state == "error"
    assert "GUID_OPTIONS" in comp.status
    assert not sent(ap, "SET_ATTITUDE_TARGET")
    comp.close()


def test_malformed_bytes_are_counted_not_fatal():
    ap, comp = make(ap_kw={"alt": 40.0, "mode": "GUIDED", "armed": True})
    fly(ap, comp, 1.0)
    ap.mav.write(b"\xfd\x09\x00\x00\x00\x01\x01\x1e\x00\x00garbage-not-mavlink\x00\x01")
    ap.mav.write(b"\x00" * 40)
    fly(ap, comp, 1.0)
    assert comp.link.counters["bad_data"] >= 1
    assert comp.state == "engaged" and comp.counters.get("errors", 0) == 0
    comp.close()


def test_reboot_in_flight_reinitialises():
    ap, comp = make(ap_kw={"alt": 40.0, "mode": "GUIDED", "armed": True})
    fly(ap, comp, 2.0)
    assert comp.state == "engaged"
    ap.t = 0.0  # the autopilot restarts its clock
    ap._next_hb = 0.0
    ap._next_send.clear()
    fly(ap, comp, 0.1)
    assert comp.link.reboots == 1
    assert "rebooted" in "".join(m.text for m in sent(ap, "STATUSTEXT"))
    fly(ap, comp, 2.0)
    assert comp.state == "engaged"  # still GUIDED, armed, in the air: re-engaged
    comp.close()


def test_log_has_every_topic(tmp_path):
    from companion.log.reader import read_json_topic

    path = tmp_path / "c.mcap"
    ap, comp = make(log_path=path, ap_kw={"alt": 40.0, "mode": "GUIDED", "armed": True})
    fly(ap, comp, 2.0)
    comp.close()
    for topic in (
        "/mavlink/in",
        "/mavlink/out",
        "/range",
        "/plan",
        "/command",
        "/safety",
        "/health",
        "/state",
        "/config",
        "/events",
    ):
        assert read_json_topic(path, topic), topic
    out = read_json_topic(path, "/mavlink/out")
    assert {"msgid", "sysid", "compid", "raw", "fields"} <= set(out[0])
    assert any("engaged" in e["text"] for e in read_json_topic(path, "/events"))
    cmd = read_json_topic(path, "/command")
    assert cmd[0]["compute_ms"] > 0 and [c["n"] for c in cmd] == list(range(1, len(cmd) + 1))
    hits = [r for r in read_json_topic(path, "/range") if r["accepted"]]
    assert hits and all(r["variance"] > 0 for r in hits)
    # state topics are written when they change, not every cycle
    assert len(read_json_topic(path, "/health")) < len(cmd) / 10


def ticks_of(ap):
    """The lockstep ticks: TIMESYNC requests stamped with a report's time in whole ms (the clock-offset
    requests the link sends every second are stamped with the local clock, never a whole ms)."""
    return [m for m in sent(ap, "TIMESYNC") if m.tc1 == 0 and m.ts1 % 1_000_000 == 0]


def test_lockstep_answers_every_report_with_a_timesync_while_it_sends_no_setpoint():
    ap, comp = make(link__lockstep=True)  # on the ground, no auto take-off: waits, sends no setpoint
    fly(ap, comp, 1.0)
    ticks = ticks_of(ap)
    assert len(ticks) >= 90
    ms = [m.ts1 // 1_000_000 for m in ticks]  # one per report, stamped with its time (10 ms apart)
    assert all(b - a == 10 for a, b in zip(ms, ms[1:], strict=False)) and ms[-1] >= comp._pos.t * 1000 - 10
    assert not sent(ap, "SET_ATTITUDE_TARGET") and not sent(ap, "SET_POSITION_TARGET_LOCAL_NED")
    # engaged, the setpoints are the answer: no more ticks
    ap, comp = make(link__lockstep=True, ap_kw={"alt": 40.0, "mode": "GUIDED", "armed": True})
    fly(ap, comp, 1.0)
    n = len(ticks_of(ap))
    fly(ap, comp, 1.0)
    assert comp.state == "engaged" and len(ticks_of(ap)) == n
    # without lockstep a companion never sends them (only the 1 Hz clock-offset requests)
    ap, comp = make()
    fly(ap, comp, 1.0)
    assert not ticks_of(ap) and 1 <= len(sent(ap, "TIMESYNC")) <= 2


def test_a_burst_of_queued_reports_is_answered_once_on_the_newest_with_every_range_in_the_map():
    ap, comp = make(ap_kw={"alt": 40.0, "mode": "GUIDED", "armed": True})
    fly(ap, comp, 2.0)
    assert comp.state == "engaged"
    cycles, ranges = comp.counters["cycles"], comp.pipeline.estimator.counters.copy()
    ap._read()  # what the companion sent before the burst
    n_sent = len(sent(ap, "SET_POSITION_TARGET_LOCAL_NED"))
    for _ in range(5):  # five periods queued (0.05 s: not stale)
        ap.step(0.01)
        ap.wall[0] += 0.01  # the companion's clock goes on while it does not run
    comp.spin_once()
    ap._read()
    assert comp.counters["cycles"] == cycles + 1  # one cycle, not five
    sps = sent(ap, "SET_POSITION_TARGET_LOCAL_NED")
    assert len(sps) == n_sent + 1
    assert sps[-1].time_boot_ms == round(ap.t * 1000)  # on the newest state
    seen = {
        k: comp.pipeline.estimator.counters[k] - ranges.get(k, 0) for k in comp.pipeline.estimator.counters
    }
    assert sum(seen.values()) >= 5, seen  # every one of the five range samples reached the map stage
    assert comp.state == "engaged"


def test_a_stall_is_stale_data_the_autopilot_holds_and_the_companion_reengages_by_itself():
    ap, comp = make(controller__name="pid", ap_kw={"alt": 40.0, "mode": "GUIDED", "armed": True})
    fly(ap, comp, 2.0)
    assert comp.state == "engaged"
    for _ in range(30):  # the companion stalls 0.3 s; the autopilot (and the local clock) go on
        ap.step(0.01)
        ap.wall[0] += 0.01
    n_att = len(sent(ap, "SET_ATTITUDE_TARGET"))
    fly(ap, comp, 0.05)
    assert (
        comp.state == "stale" and "no control cycle for 0.31 s" in comp.status
    )  # 30 periods + the one it wakes on
    assert len(sent(ap, "SET_ATTITUDE_TARGET")) == n_att  # no attitude target on stale data
    fly(ap, comp, 1.5, until=lambda: ap.mode == "BRAKE")
    assert ap.mode == "BRAKE"  # no RC_CHANNELS: no pilot known, LOITER could descend
    texts = "".join(m.text for m in sent(ap, "STATUSTEXT"))
    assert "stale" in texts and "stopped commanding attitude" in texts
    fly(ap, comp, 3.0, until=lambda: comp.state == "engaged")
    assert comp.state == "engaged" and ap.mode == "GUIDED" and "re-engaged" in comp.status
    n_att = len(sent(ap, "SET_ATTITUDE_TARGET"))
    fly(ap, comp, 0.5)
    assert len(sent(ap, "SET_ATTITUDE_TARGET")) > n_att + 40  # streaming again
    comp.close()


def test_a_companion_slower_than_the_stream_still_answers_within_the_stale_bound():
    # Reading slower than the messages come, a wake that drains "everything the link has" never ends:
    # no cycle, no hold (the free-running 4x SITL under load: 0 cycles in 37 s of its time). Here 1 s of
    # reports is queued and every look at the clock costs 1 ms: the wake answers once 0.1 s has passed
    # and reads the rest in the next wakes (before: one wake read all 300 messages)
    a, b = pipe_pair()
    ap = ScriptedAutopilot(a, terrain=lambda x: 0.0, alt=40.0, mode="GUIDED", armed=True)
    local, slow = [0.0], [False]

    def clock():
        local[0] += 0.001 if slow[0] else 0.0
        return local[0]

    comp = Companion(load_config(None, {"planner": {"name": "gaussian"}}), b, clock=clock)
    for _ in range(200):
        ap.step(0.01)
        local[0] += 0.01
        comp.spin_once()
    assert comp.state == "engaged"
    for _ in range(100):
        ap.step(0.01)
        local[0] += 0.01
    slow[0] = True
    answered, t_newest = comp.freshness.last_t, ap.t
    n = comp.spin_once()
    assert 0 < n < 300
    assert answered < comp.freshness.last_t < t_newest - 0.5  # it answered a state from early in the queue
    assert comp.state == "stale"  # which is old: the autopilot holds
    while comp.spin_once():
        pass
    assert comp.freshness.last_t == pytest.approx(t_newest)  # and caught up


@pytest.mark.parametrize("tilt", [0.0, 45.0])
def test_progress_shows_the_clearance_over_the_ground_seen_and_where(tilt):
    # a level vehicle 40 m over flat ground, about 15 m flown: a downward beam lands under it and sees nothing
    # ahead, a 45 deg one lands 35 m ahead on the 5 m step past 30 m: 35 m over the ground it sees there
    ap, comp = make(
        ap_kw={"alt": 40.0, "mode": "GUIDED", "armed": True, "tilt_deg": tilt},
        mission__tilt_deg=tilt, planner__name="qp",
    )  # fmt: skip
    fly(ap, comp, 1.5)
    assert comp.state == "engaged", comp.status
    p = comp.progress()
    newest = comp.pipeline.terrain.newest
    assert p["clearance_m"] == pytest.approx(p["alt"] - newest[1]) and p["seen_ahead_m"] == newest[0] - p["x"]
    if tilt == 0.0:
        assert p["clearance_m"] == pytest.approx(40.0, abs=1.0) and -1.0 < p["seen_ahead_m"] <= 0.1
        assert p["look_ahead"].startswith("no look-ahead: following the ground seen")
    else:
        assert p["clearance_m"] == pytest.approx(35.0, abs=1.0) and p["x"] + p["seen_ahead_m"] > 30.0
        assert p["seen_ahead_m"] == pytest.approx(35.0, abs=1.5)  # (40 - 5) m x tan 45 deg
        assert p["look_ahead"] is None
    comp.close()


def test_run_waits_for_the_link_after_each_wake_that_read_it_dry():
    """One wake per report: a wake that read everything waits for the link's descriptor (select returns at
    once when more came meanwhile); the old loop spun again first, to find nothing -- two wakes a report."""
    ap, comp = make(ap_kw={"alt": 40.0, "mode": "GUIDED", "armed": True})
    fly(ap, comp, 1.0)
    mav = comp.link.mav
    mav.fd = 99  # a descriptor link (UDP, serial): run() waits in mav.select between wakes
    waits, wakes = [], []
    spin = comp.spin_once

    def counted_spin(max_messages=100_000):
        n = spin(max_messages)
        wakes.append((n, comp.drained))
        return n

    def select(timeout):  # the autopilot's next 10 ms arrive while the companion waits
        waits.append(timeout)
        ap.step(0.01)
        ap.wall[0] += 0.01
        if len(waits) >= 100:
            comp.done = True
        return True

    comp.spin_once, mav.select = counted_spin, select
    comp.run(idle_wait_s=0.01)
    assert len(waits) == 100 and set(waits) == {0.01}
    assert len(wakes) == 100  # one wake per 10 ms period, each followed by a wait
    assert all(n > 0 and drained for n, drained in wakes[1:])
    comp.spin_once = spin
    comp.close()


def test_a_wake_cut_short_is_not_drained():
    ap, comp = make(ap_kw={"alt": 40.0, "mode": "GUIDED", "armed": True})
    fly(ap, comp, 1.0)
    for _ in range(3):
        ap.step(0.01)
    assert comp.spin_once(max_messages=2) == 2 and not comp.drained  # more is waiting: read on, no wait
    assert comp.spin_once() > 0 and comp.drained
    assert comp.spin_once() == 0 and comp.drained
    comp.close()

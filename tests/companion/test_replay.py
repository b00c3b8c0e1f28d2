"""Replay: a log replayed with its own config reproduces every recorded setpoint exactly."""

import base64
import json
import struct

import pytest

from companion.app import Companion
from companion.cli import main
from companion.config import load_config
from companion.link.memory import pipe_pair
from companion.log.reader import read_log
from companion.replay import ReplayError, read_recording, replay, replay_config, replay_file
from tests.companion.scripted import ScriptedAutopilot


def flight(path, seconds, sections, ap_kw):
    a, b = pipe_pair()
    ap = ScriptedAutopilot(a, terrain=lambda x: 5.0 if 20 < x < 40 else 0.0, **ap_kw)
    # the companion's clock advances with the script, not with the wall (a scripted 10 ms takes what
    # this machine's load makes it: the data ages would be that machine's)
    comp = Companion(load_config(None, sections), b, log_path=path, clock=lambda: ap.t)
    for _ in range(int(seconds / 0.01)):
        ap.step(0.01)
        comp.spin_once()
        if comp.done:
            break
    comp.close()
    return ap


@pytest.fixture(scope="module")
def takeoff_log(tmp_path_factory):
    """Auto take-off, position mode on ArduPilot, 40 m over the step, then hold."""
    path = tmp_path_factory.mktemp("replay") / "takeoff.mcap"
    sections = {
        "planner": {"name": "gaussian"},
        "mission": {"auto_takeoff": True, "distance_m": 40.0, "clearance_m": 20.0},
    }
    ap = flight(path, 30.0, sections, {})
    assert ap.mode == "BRAKE"  # no RC_CHANNELS from the scripted autopilot: no pilot known
    return path, ap


@pytest.fixture(scope="module")
def pilot_log(tmp_path_factory):
    """The pilot has it in GUIDED in the air; position mode, cubic planner."""
    path = tmp_path_factory.mktemp("replay") / "pilot.mcap"
    sections = {"planner": {"name": "cubic"}, "mission": {"distance_m": 30.0}}
    flight(path, 8.0, sections, {"alt": 40.0, "mode": "GUIDED", "armed": True})
    return path


def test_replay_with_its_own_config_reproduces_every_setpoint(takeoff_log):
    path, ap = takeoff_log
    res = replay_file(path)
    assert res.compared > 100
    assert len(res.recorded_setpoints) == len(ap.setpoints)  # everything the autopilot received
    assert res.mismatches == 0
    for got, want in zip(res.setpoints, res.recorded_setpoints, strict=True):
        assert got.to_dict() == want.to_dict()  # every field, bit for bit (float32 on the wire)
    assert res.metrics["replay"]["speedup"] > 1.0
    assert res.error is None


def test_replay_attitude_mode_log(tmp_path):
    path = tmp_path / "att.mcap"
    sections = {"planner": {"name": "qp"}, "controller": {"name": "pid"}}
    ap = flight(path, 4.0, sections, {"alt": 40.0, "mode": "GUIDED", "armed": True})
    res = replay_file(path)
    assert res.compared > 100 and res.mismatches == 0
    assert res.compared - len(ap.setpoints) in (0, 1)  # the last one may still be in the pipe
    assert {m.get_type() for m in res.setpoints} == {"SET_ATTITUDE_TARGET"}


def test_replay_position_mode_log_too(pilot_log):
    res = replay_file(pilot_log)
    assert res.compared > 100 and res.mismatches == 0
    assert {m.type_mask for m in res.setpoints} == {0x09C0}


def test_replay_with_another_planner_engages_at_the_same_point(pilot_log):
    rec = read_recording(pilot_log)
    cfg = replay_config(rec, overrides={"planner": {"name": "none"}})
    assert cfg.planner.name == "none"
    res = replay(rec, cfg)
    assert res.setpoints[0].time_boot_ms == res.recorded_setpoints[0].time_boot_ms
    assert res.mismatches > 0  # a different planner flies differently


def _write_tlog(mcap_path, tlog_path, keep_statustext=True):
    """A .tlog of the same flight: every packet in and out, in order, 8-byte timestamps (without the
    companion's STATUSTEXT unless ``keep_statustext``)."""
    res = read_log(mcap_path, ["/mavlink/in", "/mavlink/out"])
    if not keep_statustext:
        res.messages = [
            m
            for m in res.messages
            if not (m[0] == "/mavlink/out" and json.loads(m[2])["type"] == "STATUSTEXT")
        ]
    with open(tlog_path, "wb") as fh:
        for _topic, t, payload in res.messages:
            raw = base64.b64decode(json.loads(payload)["raw"])
            fh.write(struct.pack(">Q", int(t * 1e6) + 1_700_000_000_000_000) + raw)


def test_tlog_replay_engages_from_the_heartbeat_and_reproduces(pilot_log, tmp_path):
    tlog = tmp_path / "flight.tlog"
    _write_tlog(pilot_log, tlog, keep_statustext=False)  # e.g. a ground station's tlog
    rec = read_recording(tlog)
    assert rec.engage_at is None and rec.recorded_setpoints
    cfg = replay_config(rec, overrides={"planner": {"name": "cubic"}, "mission": {"distance_m": 30.0}})
    res = replay(rec, cfg)
    assert res.compared > 100 and res.mismatches == 0


def test_tlog_replay_engages_where_the_companion_said_so(pilot_log, tmp_path):
    """With the companion's own STATUSTEXT state texts in the tlog (``run --tlog``), replay engages at the
    same inbound message as the MCAP's /state records."""
    tlog = tmp_path / "flight.tlog"
    _write_tlog(pilot_log, tlog)
    rec = read_recording(tlog)
    assert rec.engage_at == read_recording(pilot_log).engage_at and rec.engage_at
    cfg = replay_config(rec, overrides={"planner": {"name": "cubic"}, "mission": {"distance_m": 30.0}})
    res = replay(rec, cfg)
    assert res.compared > 100 and res.mismatches == 0


def test_truncated_log_replays_what_is_readable(takeoff_log, tmp_path):
    path, _ = takeoff_log
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    res = replay_file(cut)
    assert res.error and "damaged after" in res.error and str(cut) in res.error
    assert res.metrics["replay"]["messages"] > 0
    n = min(len(res.setpoints), len(res.recorded_setpoints))
    assert n > 50  # what was readable was replayed, and matches the recording exactly
    assert [m.to_dict() for m in res.setpoints[:n]] == [m.to_dict() for m in res.recorded_setpoints[:n]]


def test_not_a_log_is_a_clear_error(tmp_path):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"hello, not mcap")
    with pytest.raises(ReplayError, match="not an MCAP"):
        replay_file(bad)
    with pytest.raises(FileNotFoundError):
        replay_file(tmp_path / "missing.mcap")
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(b"\x00\x01" * 100)
    with pytest.raises(ReplayError, match="no inbound MAVLink"):
        replay_file(junk)


def test_cli_replay_writes_metrics(pilot_log, tmp_path, capsys):
    out = tmp_path / "m.json"
    assert main(["replay", str(pilot_log), "--out", str(out)]) == 0
    m = json.loads(out.read_text())
    assert m["replay"]["mismatches"] == 0 and m["cycle_ms"]["n"] > 100
    assert m["cycle_ms"]["median"] > 0


def test_replay_reproduces_a_stale_episode_and_the_re_engagement(tmp_path):
    # the live companion stalls 0.3 s (the autopilot goes on), goes stale, holds, re-engages; the
    # replay answers where the log did, so it sees the same gap and sends the same setpoints
    path = tmp_path / "stall.mcap"
    a, b = pipe_pair()
    ap = ScriptedAutopilot(a, terrain=lambda x: 0.0, alt=40.0, mode="GUIDED", armed=True)
    comp = Companion(
        load_config(None, {"planner": {"name": "gaussian"}}), b, log_path=path, clock=lambda: ap.t
    )
    for i in range(600):
        ap.step(0.01)
        if not 200 <= i < 230:
            comp.spin_once()
    comp.close()
    res = replay_file(path)
    assert _states(path)[-3:] == ["stale", "engaged", "closed"], _states(path)
    assert res.compared > 300 and res.mismatches == 0


def _states(path):
    from companion.log.reader import read_json_topic

    return [r["state"] for r in read_json_topic(path, "/state")]


def test_a_lockstep_flights_tlog_is_replayed_in_lockstep(tmp_path):
    # In lockstep the autopilot waits for each answer: the live companion measures no data ages (only
    # its own gaps, in autopilot time), so neither may its replay. A .tlog has no config; the companion's
    # lockstep ticks in it say how it flew. Here a recorder's tlog whose clock paused 0.5 s at 3 s
    path, tlog = tmp_path / "lockstep.mcap", tmp_path / "lockstep.tlog"
    a, b = pipe_pair()
    ap = ScriptedAutopilot(a, terrain=lambda x: 0.0, alt=40.0, mode="GUIDED", armed=True)
    cfg = load_config(None, {"planner": {"name": "gaussian"}, "link": {"lockstep": True, "sysid": 1}})
    comp = Companion(cfg, b, log_path=path, clock=lambda: ap.t)
    for _ in range(600):
        ap.step(0.01)
        comp.spin_once()
    comp.close()
    with open(tlog, "wb") as fh:
        for _topic, t, payload in read_log(path, ["/mavlink/in", "/mavlink/out"]).messages:
            stamp = t + (0.5 if t >= 3.0 else 0.0)
            fh.write(struct.pack(">Q", int(stamp * 1e6) + 1_700_000_000_000_000))
            fh.write(base64.b64decode(json.loads(payload)["raw"]))
    rec = read_recording(tlog)
    assert rec.lockstep and not read_recording(path).lockstep  # (the MCAP has its config instead)
    overrides = {"planner": {"name": "gaussian"}, "link": {"sysid": 1}}  # as the flight took its autopilot
    res = replay(rec, replay_config(rec, overrides=overrides))
    assert replay_config(rec, overrides=overrides).link.lockstep
    assert res.compared > 500 and res.mismatches == 0

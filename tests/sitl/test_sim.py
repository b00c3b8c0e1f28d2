"""Simulator loop: malformed input, truth log contents, crash detection, clock/pacing, lockstep logic."""

from __future__ import annotations

import json
import os

os.environ.setdefault("MAVLINK20", "1")

import pytest

from companion.link.memory import pipe_pair
from companion.log.reader import read_log
from sitl.clock import Pacer, VirtualClock
from sitl.sim import SimConfig, Simulator
from sitl.truthlog import TRUTH_SCHEMA


def _sim(tmp_path=None, **cfg):
    cfg.setdefault("terrain", "flat")
    a, b = pipe_pair()
    path = None if tmp_path is None else str(tmp_path / "truth.mcap")
    return Simulator(SimConfig(**cfg), [a], truth_log_path=path), b


def _run(sim, b, seconds, each=None):
    got = []
    for _ in range(int(round(seconds / 0.01))):
        if each:
            each()
        sim.step_period()
        while (m := b.recv_msg()) is not None:
            got.append(m)
    return got


def test_garbage_and_bad_crc_are_counted_and_valid_messages_still_handled():
    sim, b = _sim()
    good = b.mav.command_long_encode(1, 1, 511, 0, 30, 100000, 0, 0, 0, 0, 0).pack(b.mav)
    bad_crc = bytearray(b.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(b.mav))
    bad_crc[-1] ^= 0xFF
    b.write(b"\x00\x01\x02hello garbage" + bytes(bad_crc) + good + b"\xfd\xfe")
    got = _run(sim, b, 0.05)
    acks = [m for m in got if m.get_type() == "COMMAND_ACK"]
    assert [(m.command, m.result) for m in acks] == [(511, 0)]  # the good one was handled
    assert not sim.armed
    s = sim.stats
    assert s["malformed_messages"] >= 2 and s["malformed_bytes"] >= 16
    assert sim.autopilot.streams.interval_us(30) == 100000


def test_truth_log_at_a_lower_rate_keeps_every_nth_physics_step(tmp_path):
    sim, b = _sim(tmp_path, terrain="step", truth_rate_hz=100.0)
    _run(sim, b, 0.5)
    sim.close()
    rows = [json.loads(p) for topic, _, p in read_log(tmp_path / "truth.mcap").messages if topic == "/truth"]
    assert len(rows) == 50  # 0.5 s at 100 Hz
    assert [r["t"] for r in rows[:3]] == pytest.approx([0.01, 0.02, 0.03])
    with pytest.raises(ValueError, match="truth_rate_hz"):
        _sim(truth_rate_hz=-1.0)


def test_truth_log_has_spec_fields_one_row_per_physics_step(tmp_path):
    sim, b = _sim(tmp_path, terrain="step")
    _run(sim, b, 0.5)
    sim.close()
    res = read_log(tmp_path / "truth.mcap")
    rows = [json.loads(p) for topic, _, p in res.messages if topic == "/truth"]
    assert len(rows) == 200  # 0.5 s at 0.0025 s
    spec = {
        "t",
        "x",
        "alt",
        "vx",
        "vz_up",
        "pitch",
        "terrain",
        "clearance",
        "range_true",
        "thrust",
        "armed",
        "mode",
    }
    assert spec <= set(rows[0]) and {"range_meas", "crashed", "flavor"} <= set(rows[0])
    assert set(rows[0]) == set(TRUTH_SCHEMA["properties"])
    assert rows[0]["t"] == pytest.approx(0.0025) and rows[-1]["t"] == pytest.approx(0.5)
    assert (
        rows[-1]["mode"] == "STABILIZE" and rows[-1]["armed"] is False and rows[-1]["flavor"] == "ardupilot"
    )
    assert rows[-1]["clearance"] == pytest.approx(rows[-1]["alt"] - rows[-1]["terrain"])


def test_truth_log_readable_with_the_mcap_reader(tmp_path):
    from mcap.reader import make_reader

    sim, b = _sim(tmp_path)
    _run(sim, b, 0.1)
    sim.close()
    with open(tmp_path / "truth.mcap", "rb") as fh:
        msgs = list(make_reader(fh).iter_messages(topics=["/truth"]))
    assert len(msgs) == 40
    schema, channel, _ = msgs[0]
    assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
    assert json.loads(schema.data)["title"] == "sitl.Truth"


def test_flying_into_a_vertical_face_is_a_crash(tmp_path):
    # step terrain: a 5 m face at x = 50 m; fly at 3 m altitude toward it
    sim, b = _sim(tmp_path, terrain="step", noise="none")
    c = b.mav
    _run(sim, b, 1.1)
    c.command_long_send(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0)
    c.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    c.command_long_send(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 3)
    _run(sim, b, 4.0)

    def feed():
        c.set_position_target_local_ned_send(0, 1, 1, 1, 0x0DC7, 0, 0, 0, 8.0, 0, 0, 0, 0, 0, 0, 0)

    got = _run(sim, b, 12.0, feed)
    assert sim.stats["crashes"] == 1 and sim.crashed and not sim.armed
    assert sim.truth.x == pytest.approx(50.0, abs=0.3)
    assert any(m.get_type() == "STATUSTEXT" and m.text.startswith("Crash") for m in got)
    sim.close()
    rows = [json.loads(p) for t, _, p in read_log(tmp_path / "truth.mcap").messages]
    assert rows[-1]["crashed"] is True


def test_virtual_clock_counts_steps_without_drift():
    c = VirtualClock(0.0025)
    for _ in range(400 * 1000):
        c.advance()
    assert c.t == 1000.0


def test_pacer_sleeps_to_hold_the_speedup():
    wall = [0.0]
    slept = []

    def sleep(s):
        slept.append(s)
        wall[0] += s

    p = Pacer(10.0, wall=lambda: wall[0], sleep=sleep)
    p.reset(0.0)
    p.wait_until(1.0)  # 1 simulated second at 10x = 0.1 s wall
    assert slept == [pytest.approx(0.1)]
    assert Pacer(0.0).wait_until(5.0) == 0.0


def _into_free_run(sim):
    for _ in range(3):
        sim.step_period()
        sim.wait_for_peer()
    assert sim.lockstep.timeouts_in_row == 3 and sim.stats["lockstep_timeouts"] == 3
    sim.step_period()
    sim.wait_for_peer()  # free-running: no wait, no new timeout counted
    assert sim.stats["lockstep_timeouts"] == 3


def test_lockstep_free_runs_after_three_timeouts_and_resumes_on_a_setpoint():
    sim, b = _sim(lockstep=True, lockstep_timeout_s=0.001)
    _into_free_run(sim)
    # a stale setpoint (stamped long before the latest report) leaves free-run: the SITL waits again
    b.mav.set_attitude_target_send(10, 1, 1, 0b111, [1, 0, 0, 0], 0, 0, 0, 0.0)
    sim.step_period()  # the message is drained here
    sim.wait_for_peer()
    assert not sim.lockstep.free_running
    assert sim.stats["lockstep_timeouts"] == 4  # waiting again (and timed out once)


def test_lockstep_heartbeats_alone_do_not_end_free_run():
    sim, b = _sim(lockstep=True, lockstep_timeout_s=0.001)
    _into_free_run(sim)
    for _ in range(5):  # a GCS heartbeating every period, no setpoint stream
        b.mav.heartbeat_send(6, 8, 0, 0, 4)
        sim.step_period()
        sim.wait_for_peer()
    assert sim.stats["lockstep_timeouts"] == 3  # still free-running: no period waited for a timeout


def test_lockstep_setpoint_stamped_zero_answers_the_latest_report():
    sim, b = _sim(lockstep=True, lockstep_timeout_s=0.001)
    sim.step_period()
    assert sim.lockstep.await_ms > 0  # a LOCAL_POSITION_NED went out, stamped with the sim time
    b.mav.set_attitude_target_send(0, 1, 1, 0b111, [1, 0, 0, 0], 0, 0, 0, 0.0)
    sim.wait_for_peer()  # drains the unstamped setpoint: the answer, no timeout
    assert sim.stats["lockstep_timeouts"] == 0
    assert sim.lockstep.answered_ms == sim.lockstep.await_ms


def test_lockstep_timesync_tick_answers_like_a_setpoint():
    # companion --lockstep: with no setpoint due (take-off), a TIMESYNC request stamped with the report's
    # time in ns answers it; the SITL waits for nothing and does not free-run
    sim, b = _sim(lockstep=True, lockstep_timeout_s=0.001)
    for _ in range(10):
        sim.step_period()
        b.mav.timesync_send(0, sim.lockstep.await_ms * 1_000_000)
        sim.wait_for_peer()
    assert sim.stats["lockstep_timeouts"] == 0 and not sim.lockstep.free_running
    assert sim.lockstep.answered_ms == sim.lockstep.await_ms >= 90  # the latest of 10 periods of 10 ms
    replies = [m for m in _drain(b) if m.get_type() == "TIMESYNC"]
    assert replies and replies[-1].tc1 > 0  # still answered as a TIMESYNC request


@pytest.mark.parametrize(
    "ts1_of",
    [
        lambda ms: (ms + 10) * 1_000_000,  # from the future: not an answer to anything sent
        lambda ms: ms * 1_000_000 + 1,  # not whole ms: some other clock (a GCS's own)
        lambda ms: 1_765_000_000 * 10**9,  # a unix-epoch clock
    ],
)
def test_lockstep_ignores_timesync_from_other_clocks(ts1_of):
    sim, b = _sim(lockstep=True, lockstep_timeout_s=0.001)
    sim.step_period()
    b.mav.timesync_send(0, ts1_of(sim.lockstep.await_ms))
    sim.wait_for_peer()
    assert sim.stats["lockstep_timeouts"] == 1 and sim.lockstep.answered_ms < sim.lockstep.await_ms


def _drain(b) -> list:
    out = []
    while (m := b.recv_msg()) is not None:
        out.append(m)
    return out


class _FakeWall:
    """A wall clock that only moves when slept on (the pace is then exactly the sleeps)."""

    def __init__(self):
        self.now = 100.0
        self.slept = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.now += s


@pytest.mark.parametrize("free_run", [4.0, 20.0, 40.0])
def test_lockstep_free_run_is_paced_at_free_run_speedup(free_run):
    wall = _FakeWall()
    a, b = pipe_pair()
    cfg = SimConfig(terrain="flat", lockstep=True, lockstep_timeout_s=0.001, free_run_speedup=free_run)
    sim = Simulator(cfg, [a], wall=wall, sleep=wall.sleep)
    sim.run(duration_s=2.0)
    assert sim.t == pytest.approx(2.0)
    assert sim.stats["lockstep_timeouts"] == 3  # then free-running: no more waits
    # free-running from the 4th period (t = 0.04 s, where the pacer is anchored) to t = 2.0 s
    assert sum(wall.slept) == pytest.approx(1.96 / free_run)
    assert len(wall.slept) == 196 and wall.slept[0] == pytest.approx(0.01 / free_run)


def test_lockstep_free_run_pace_from_the_cli():
    from sitl.cli import build_parser, config_from_args

    wall = _FakeWall()
    a, b = pipe_pair()
    cfg = config_from_args(build_parser().parse_args(["--lockstep", "--speedup", "10", "--terrain", "flat"]))
    sim = Simulator(cfg, [a], wall=wall, sleep=wall.sleep)
    assert sim.pacer.speedup == 0.0  # lockstep: no pacing while the companion answers
    sim.run(duration_s=1.04)
    assert sum(wall.slept) == pytest.approx(1.0 / 10.0)


def test_lockstep_free_run_speedup_must_be_positive():
    a, b = pipe_pair()
    with pytest.raises(ValueError, match="free_run_speedup must be > 0"):
        Simulator(SimConfig(terrain="flat", lockstep=True, free_run_speedup=0.0), [a])
    Simulator(SimConfig(terrain="flat", lockstep=False, free_run_speedup=0.0), [a]).close()  # unused: fine

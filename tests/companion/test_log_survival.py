"""Logs that survive: SIGKILL either process mid-flight and both MCAP files still open with the ``mcap``
package's standard reader; the companion's log replays; an unwritable path or a full disk is refused
before take-off (exit 2)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from companion.cli import main as companion_main
from companion.log.mcap_log import LogPathError, McapLog
from companion.log.reader import read_json_topic
from companion.log.topics import CompanionLog
from companion.replay import replay_file
from tools.fly import Scenario, companion_args, free_udp_port, sitl_args


def standard_read(path: Path) -> dict[str, int]:
    """Messages per topic as ``make_reader(f).iter_messages()`` gives them (raises on a broken file)."""
    counts: dict[str, int] = {}
    with open(path, "rb") as fh:
        for _schema, channel, _message in make_reader(fh).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


_WRITER = """
import os, sys
from companion.log.mcap_log import McapLog
log = McapLog(sys.argv[1], chunk_size=2048)
log.channel("/n")
for i in range(int(sys.argv[2])):
    log.write("/n", i * 0.01, {"i": i})
print(flush=True)
sys.stdin.readline()  # killed here, the chunk in progress never closed
"""


def test_an_unclosed_log_is_a_complete_mcap_file_after_every_chunk(tmp_path):
    path = tmp_path / "k.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(path), "5000"], stdin=subprocess.PIPE, stdout=subprocess.PIPE
    )
    try:
        proc.stdout.readline()
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    with open(path, "rb") as fh:
        got = [m.log_time for _s, _c, m in make_reader(fh).iter_messages()]
    # every closed chunk is there, in order; only the open chunk (< 2 KB of ~20 B records) is lost
    assert got == [round(i * 0.01 * 1e9) for i in range(len(got))]
    assert 5000 - 110 < len(got) < 5000


def test_a_chunk_closes_after_chunk_s_of_log_time(tmp_path):
    """At a low message rate the size limit alone would keep minutes in memory: time closes chunks."""
    log = McapLog(tmp_path / "slow.mcap", chunk_s=1.0)
    log.channel("/n")
    for i in range(50):  # 10 s at 5 Hz: well under 256 KB
        log.write("/n", i * 0.2, {"i": i})
    assert standard_read(tmp_path / "slow.mcap") == {"/n": 45}  # the chunks of s 0-9 are on disk
    log.close()
    assert standard_read(tmp_path / "slow.mcap") == {"/n": 50}


@pytest.mark.loopback
def test_sigkill_both_processes_mid_flight_leaves_logs_that_open_and_replay(tmp_path):
    scn = Scenario(distance_m=2000.0, start="airborne", controller="mpc", mode="attitude")
    port = free_udp_port()
    truth, comp_log = tmp_path / "truth.mcap", tmp_path / "companion.mcap"
    comp = subprocess.Popen(
        [sys.executable, "-m", "companion", *companion_args(scn, f"udpin:127.0.0.1:{port}", comp_log)],
        stderr=subprocess.PIPE,
        text=True,
    )
    comp.stderr.readline()  # bound: the SITL may speak now
    sitl = subprocess.Popen(
        [sys.executable, "-m", "sitl", *sitl_args(scn, f"udpout:127.0.0.1:{port}", truth)],
        stderr=subprocess.DEVNULL,
    )
    engaged = threading.Event()

    def read_stderr():  # drain it (a full pipe would block the companion), note the engagement
        for line in comp.stderr:
            if "engaged" in line:
                engaged.set()

    threading.Thread(target=read_stderr, daemon=True).start()
    try:
        assert engaged.wait(120), "the companion never engaged"
        for _ in range(2400):  # until both logs hold a good stretch of cruise (polled, not timed)
            if comp_log.stat().st_size > 300_000 and truth.stat().st_size > 1_500_000:
                break
            time.sleep(0.05)
    finally:
        for p in (sitl, comp):  # mid-flight, no warning
            if p.poll() is None:
                os.kill(p.pid, signal.SIGKILL)
        for p in (sitl, comp):
            p.wait(timeout=30)
    assert sitl.returncode == -signal.SIGKILL and comp.returncode == -signal.SIGKILL
    t = standard_read(truth)
    c = standard_read(comp_log)
    assert t["/truth"] > 1000
    assert c["/mavlink/in"] > 1000 and c["/command"] > 100 and c["/config"] == 1
    res = replay_file(comp_log)
    assert res.error is None  # a killed log is complete up to its last chunk, not damaged
    n = min(len(res.setpoints), len(res.recorded_setpoints))
    assert n > 100 and res.mismatches == 0


def test_an_unwritable_log_path_is_refused_before_take_off(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(LogPathError, match="cannot write log"):
        McapLog(blocker / "sub" / "c.mcap")
    code = companion_main(["run", "--connect", "udpin:127.0.0.1:0", "--log", str(blocker / "c.mcap")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write log" in err[0] and str(blocker) in err[0]


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full (Linux)")
def test_a_full_disk_is_refused_before_take_off(tmp_path, monkeypatch, capsys):
    """/dev/full: every write fails with ENOSPC, as a full SD card does."""
    with pytest.raises(LogPathError, match="No space left on device"):
        McapLog("/dev/full")
    with pytest.raises(LogPathError, match="MB free on its disk"):
        McapLog(tmp_path / "c.mcap", min_free_bytes=1 << 60)
    monkeypatch.setattr(CompanionLog, "MIN_FREE_BYTES", 1 << 60)  # the companion's own floor (16 MB)
    code = companion_main(["run", "--connect", "udpin:127.0.0.1:0", "--log", str(tmp_path / "c.mcap")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "MB free on its disk" in err[0]


def _flight(tmp_path, name, slow_sink, flavor="ardupilot", mode="position"):
    """40 m of the step over a scripted autopilot (in its offboard mode in the air); every setpoint the
    autopilot received. ``slow_sink``: every record's disk write takes 2 ms (a stalled SD card)."""
    from companion.app import Companion
    from companion.config import load_config
    from companion.link.memory import pipe_pair
    from tests.companion.scripted import ScriptedAutopilot

    a, b = pipe_pair()
    step = lambda x: 5.0 if 20 < x < 40 else 0.0  # noqa: E731
    offboard = "GUIDED" if flavor == "ardupilot" else "OFFBOARD"
    ap = ScriptedAutopilot(a, flavor=flavor, terrain=step, alt=40.0, mode=offboard, armed=True)
    sections = {"planner": {"name": "gaussian"}, "mission": {"distance_m": 40.0}, "link": {"sysid": 1}}
    if mode == "attitude":
        sections["controller"] = {"name": "pid", "mode": "attitude"}
        # the scripted vehicle stays level whatever it is sent: the follow check would hand it back
        sections["safety"] = {"follow_check": False}
    wall = [0.0]  # the companion's clock runs with the script: the machine's load cannot make data stale
    comp = Companion(
        load_config(None, sections), b, log_path=tmp_path / f"{name}.mcap", clock=lambda: wall[0]
    )
    comp.log.max_queued = 200
    comp.log.lossless = not slow_sink  # the reference flight keeps every record, whatever the machine's load
    if slow_sink:
        write = comp.log.mcap.write_bytes

        def slow(topic, t, payload):
            time.sleep(0.002)
            write(topic, t, payload)

        comp.log.mcap.write_bytes = slow
    for _ in range(3000):
        ap.step(0.01)
        wall[0] += 0.01
        comp.spin_once()
        if comp.done:
            break
    comp.close()
    return [m.to_dict() for m in ap.setpoints], comp.log.stats, comp.status


@pytest.mark.parametrize("mode", ["position", "attitude"])
@pytest.mark.parametrize("flavor", ["ardupilot", "px4"])
def test_a_slow_log_disk_changes_nothing_the_vehicle_sees(tmp_path, flavor, mode):
    fast, fast_stats, fast_status = _flight(tmp_path, "fast", False, flavor, mode)
    slow, slow_stats, slow_status = _flight(tmp_path, "slow", True, flavor, mode)
    # position mode flies the 40 m in the 30 s; the scripted autopilot's attitude model is slower (engaged)
    assert fast_status == slow_status and fast_status.startswith(("done", "engaged")), (
        fast_status,
        slow_status,
    )
    assert len(fast) > 300 and slow == fast  # every setpoint, bit for bit
    # the stalled disk: records dropped (counted, and said in the log), everything queued still written
    assert slow_stats["dropped"] > 0 and slow_stats["written"] == slow_stats["queued"]
    assert fast_stats["written"] == fast_stats["queued"] > slow_stats["written"]
    notes = read_json_topic(tmp_path / "slow.mcap", "/log")
    assert notes[-1]["dropped"] == slow_stats["dropped"] and "dropped" in notes[0]["text"]

"""MAVProxy (the real PyPI package) against the SITL, and the SITL -> MAVProxy -> companion + GCS topology.

MAVProxy runs without a terminal: interactively with its standard input a pipe (the test types the
commands and reads what MAVProxy prints), or with ``--daemon`` as a pure router. ``--state-basedir``
keeps its ``mav.tlog``/``mav.parm`` in the test's directory.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import subprocess
import time

import pytest

from sitl.autopilot.flavors import ARDUPILOT, PX4
from tests.integration._procs import (
    BIN,
    SHORT,
    Procs,
    assert_mission_flown,
    companion_cmd,
    finish,
    free_port,
    replay_json,
    sitl_cmd,
    wait_for,
)

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

pytestmark = pytest.mark.integration


def mavproxy() -> str:
    exe = BIN / "mavproxy.py"
    if not exe.exists():
        exe = shutil.which("mavproxy.py")
    assert exe, "mavproxy.py not installed: pip install -e '.[integration]' (make test does)"
    return str(exe)


class Console:
    """An interactive MAVProxy: ``send`` a command line, ``expect`` text in what it prints after it."""

    def __init__(self, procs: Procs, master: str, outs=(), extra=()):
        self.procs = procs
        argv = [mavproxy(), f"--master={master}", f"--state-basedir={procs.tmp / 'mavproxy'}"]
        argv += [f"--out={o}" for o in outs] + list(extra)
        self.p = procs.start("mavproxy", argv, stdin=subprocess.PIPE)
        self.mark = 0

    def text(self) -> str:
        return self.procs.output("mavproxy")

    def send(self, line: str) -> None:
        self.mark = len(self.text())
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()

    def expect(self, needle: str, timeout: float = 15.0) -> str:
        wait_for(lambda: needle in self.text()[self.mark :], timeout, f"MAVProxy to print {needle!r}")
        return self.text()[self.mark :]

    def until(self, line: str, needle: str, tries: int = 10, wait_s: float = 2.0) -> str:
        """Type ``line`` again every ``wait_s`` until ``needle`` is printed (a script's retry loop: the
        autopilot refuses until its position estimate is ready). The answer counts from the first try on:
        on a loaded machine MAVProxy may print it after ``wait_s``, and the next try must not hide it."""
        first = len(self.text())
        for _ in range(tries):
            self.send(line)
            self.mark = first
            try:
                return self.expect(needle, wait_s)
            except AssertionError:
                continue
        raise AssertionError(f"MAVProxy never printed {needle!r} after {tries} x {line!r}")


@pytest.mark.parametrize("flavor", ["ardupilot", "px4"])
def test_mavproxy_console_against_the_sitl(tmp_path, flavor):
    port = free_port()
    spec = ARDUPILOT if flavor == "ardupilot" else PX4
    with Procs(tmp_path) as procs:
        procs.start("sitl", sitl_cmd_plain(flavor, port))
        con = Console(procs, f"udpin:127.0.0.1:{port}", outs=[f"udpout:127.0.0.1:{free_port()}"])
        con.expect("Detected vehicle 1:1", 20)
        # the mode name MAVProxy derives from the heartbeat (type, autopilot, custom_mode)
        con.expect("Mode STABILIZE" if flavor == "ardupilot" else "Mode POSCTL")
        if flavor == "ardupilot":
            con.until("mode GUIDED", "DO_SET_MODE: ACCEPTED")
            con.expect("Mode GUIDED")  # (each expect reads everything printed since the command)
        else:
            # MAVProxy 1.8's `mode NAME` passes PX4's (base, main, sub) tuple as one float and fails for
            # every PX4; DO_SET_MODE by hand: custom, main mode 4 (AUTO), sub mode 3 (LOITER)
            con.until("long DO_SET_MODE 1 4 3", "Mode LOITER")
        con.until("arm throttle", "COMPONENT_ARM_DISARM: ACCEPTED")
        con.expect("ARMED")
        con.send("mode LOITER" if flavor == "ardupilot" else "long DO_SET_MODE 1 3")
        con.expect("Mode LOITER" if flavor == "ardupilot" else "Mode POSCTL")
        con.send("param fetch")
        con.expect(f"Received {len(spec.params)} parameters", 30)
        name, value = ("GUID_TIMEOUT", 3.0) if flavor == "ardupilot" else ("COM_OF_LOSS_T", 1.0)
        con.send(f"param show {name}")
        out = con.expect(name)
        shown = re.search(rf"{name}\s+([-+0-9.eE]+)", out)
        assert shown and float(shown.group(1)) == value, out
        con.send("exit")
        con.p.stdin.close()
        with contextlib.suppress(subprocess.TimeoutExpired):  # it may linger in its threads: Procs stops it
            con.p.wait(timeout=10)
    tlog = tmp_path / "mavproxy" / "mav.tlog"
    assert tlog.stat().st_size > 1000  # MAVProxy logged the session


def sitl_cmd_plain(flavor: str, port: int) -> list[str]:
    import sys

    return [sys.executable, "-m", "sitl", "--flavor", flavor, "--out", f"udpout:127.0.0.1:{port}",
            "--duration", "120", "--ekf-delay", "1"]  # fmt: skip


@pytest.mark.loopback
@pytest.mark.xfail(
    reason="a .tlog replay does not yet reproduce the leave sequence every time: in 1 of 5 runs (a fresh "
    "clone's make test, -n 2) the 98 hold-here targets (of 498) the live companion sent while its BRAKE "
    "request took were missing (400 replayed); the replay hands back on BRAKE as on a pilot's switch "
    "(companion/replay.py, companion/mission.py)",
    strict=False,
)
def test_sitl_mavproxy_companion_and_ground_station_at_once(tmp_path):
    """SITL -> MAVProxy (--daemon); MAVProxy -> the companion on one UDP port, a GCS on another."""
    master, comp_port, gcs_port = free_port(), free_port(), free_port()
    truth, log = tmp_path / "truth.mcap", tmp_path / "companion.mcap"
    scn = SHORT
    # The replay below reads MAVProxy's tlog, stamped by MAVProxy's clock, not the companion's: what the
    # companion decides on its own clock cannot be replayed from it. Link loss is such a decision (3 s
    # without a heartbeat, local time): on a loaded machine the lockstep SITL ran at 0.4x real time,
    # its heartbeats (1 Hz of its time) 2.5 s apart, and the companion lost the link once mid-flight,
    # its replay twice at other points (494 replayed setpoints, 491 recorded). Here the link is lost
    # only after 60 s, in the flight and in its replay, which is lockstep like the flight (no data ages).
    conf = tmp_path / "companion.toml"
    conf.write_text("[link]\nlockstep = true\nlink_timeout_s = 60.0\n")
    with Procs(tmp_path) as procs:
        procs.start(
            "mavproxy",
            [mavproxy(), f"--master=udpin:127.0.0.1:{master}", f"--out=udpout:127.0.0.1:{comp_port}",
             f"--out=udpout:127.0.0.1:{gcs_port}", "--daemon", "--streamrate=-1",
             f"--state-basedir={tmp_path / 'mavproxy'}"],
        )  # fmt: skip
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255)
        comp = procs.start(
            "companion",
            companion_cmd(scn, f"udpin:127.0.0.1:{comp_port}", log, extra=["--config", str(conf)]),
        )
        time.sleep(1.0)  # both listeners bound before the SITL speaks
        procs.start("sitl", sitl_cmd(scn, f"udpout:127.0.0.1:{master}", truth))
        try:
            hb = gcs.wait_heartbeat(timeout=20)
            assert hb is not None and hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
            # the GCS reads a parameter through MAVProxy while the companion flies
            pv = None
            for _ in range(30):  # as a ground station does: ask again until answered
                gcs.mav.param_request_read_send(1, 1, b"GUID_TIMEOUT", -1)
                # (the answers to the companion's own GUID_OPTIONS reads reach every output too)
                pv = gcs.recv_match(
                    type="PARAM_VALUE",
                    blocking=True,
                    timeout=1,
                    condition="PARAM_VALUE.param_id=='GUID_TIMEOUT'",
                )
                if pv is not None:
                    break
            assert pv is not None and pv.param_value == 3.0
            xs = []
            end = time.monotonic() + 150  # the companion gives up after --max-wall 120 s
            while comp.poll() is None and time.monotonic() < end:
                m = gcs.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=1)
                if m is not None:
                    xs.append(m.x)
        finally:
            gcs.close()
        flown = finish(procs, comp, scn, truth, log)
    assert_mission_flown(flown, scn)
    # the GCS saw the vehicle fly the mission forward
    assert xs and max(xs) - min(xs) >= 0.95 * scn.distance_m, (min(xs), max(xs))
    # MAVProxy's own telemetry log has both directions: replay flies every recorded cycle from it. Not
    # always bit for bit: MAVProxy logs the companion's "engaged" text after vehicle messages it
    # received later, so the engagement point is known to within one position report (`--tlog` is exact)
    r = replay_json(
        tmp_path / "mavproxy" / "mav.tlog", scn, tmp_path / "replay.json", ["--config", str(conf)]
    )
    assert r["recorded_setpoints"] >= 390 and abs(r["setpoints"] - r["recorded_setpoints"]) <= 1, r

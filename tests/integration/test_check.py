"""`companion check` against the SITL over UDP: a vehicle ready to fly passes, each kind of problem fails."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from tests.integration._procs import Procs, env, free_port

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

pytestmark = pytest.mark.integration


def check(port: int, *args: str, timeout: float = 60) -> tuple[int, str]:
    p = subprocess.run(
        [sys.executable, "-m", "companion", "check", "--connect", f"udpin:127.0.0.1:{port}",
         "--sample-s", "1.5", "--timeout", "10", *args],
        env=env(), capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip
    return p.returncode, p.stdout + p.stderr


def line(out: str, name: str) -> list[str]:
    return [ln for ln in out.splitlines() if re.match(rf"^\s*(ok|warn|FAIL)\s+{name}\b", ln)]


def test_check_passes_a_ready_vehicle_and_fails_each_problem(tmp_path):
    port, gcs_port = free_port(), free_port()
    with Procs(tmp_path) as procs:
        procs.start(
            "sitl",
            [sys.executable, "-m", "sitl", "--out", f"udpout:127.0.0.1:{port}", "--out",
             f"udpout:127.0.0.1:{gcs_port}", "--start-airborne", "--duration", "300"],
        )  # fmt: skip
        code, out = check(port, "--log", str(tmp_path / "logs" / "companion.mcap"), "--mode", "attitude")
        assert code == 0, out
        assert "check: ready to fly" in out
        for t in ("ATTITUDE", "LOCAL_POSITION_NED", "DISTANCE_SENSOR"):
            hz = float(re.search(rf"{t} at ([0-9.]+) Hz", out).group(1))
            assert hz == pytest.approx(100.0, rel=0.05), out
        assert "GUID_TIMEOUT = 3 s" in out and "not set: `companion run` sets it at start" in out
        # 40 m up, 45 deg beam over flat ground: 40 / cos 45 = 56.6 m along the beam, the ground at home
        rng = line(out, "range")[0]
        assert "56." in rng and "at 40.0 m altitude" in rng, rng
        assert abs(float(re.search(r"ground ([-+0-9.]+) m", rng).group(1))) < 1.0, rng

        # the rangefinder mounted at 45 deg but configured at 30
        code, out = check(port, "--tilt-deg", "30")
        assert code == 1 and line(out, "rangefinder")[0].lstrip().startswith("FAIL"), out
        assert "tilted 45.0 deg" in out and "tilt_deg = 30" in out

        # an unwritable log directory
        blocker = tmp_path / "file"
        blocker.write_text("x")
        code, out = check(port, "--log", str(blocker / "sub" / "c.mcap"))
        assert code == 1 and line(out, "log")[0].lstrip().startswith("FAIL"), out

        # a ground station sets GUID_TIMEOUT to 10 s: a stalled companion's last target flies on 10 s
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255)
        try:
            assert gcs.wait_heartbeat(timeout=10) is not None
            for _ in range(5):
                gcs.mav.param_set_send(1, 1, b"GUID_TIMEOUT", 10.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
                pv = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
                if pv is not None and pv.param_id == "GUID_TIMEOUT" and pv.param_value == 10.0:
                    break
            else:
                pytest.fail("the SITL did not take GUID_TIMEOUT = 10")
        finally:
            gcs.close()
        code, out = check(port)
        assert code == 1, out
        assert "FAIL  params       GUID_TIMEOUT = 10 s: must be in (0, 3] s" in out, out


def test_check_px4_on_the_ground(tmp_path):
    port = free_port()
    with Procs(tmp_path) as procs:
        procs.start("sitl", [sys.executable, "-m", "sitl", "--flavor", "px4", "--out",
                             f"udpout:127.0.0.1:{port}", "--duration", "120"])  # fmt: skip
        code, out = check(port)
    assert code == 0, out
    assert "px4 system 1 component 1" in out and "mode POSCTL, disarmed" in out
    assert "COM_OF_LOSS_T = 1 s" in out and "COM_OBL_RC_ACT = 0" in out
    assert "on the ground: range against altitude not checked" in out


def test_check_without_an_autopilot_fails_after_the_timeout():
    p = subprocess.run(
        [sys.executable, "-m", "companion", "check", "--connect", f"udpin:127.0.0.1:{free_port()}",
         "--timeout", "1", "-q"],
        env=env(), capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert p.returncode == 1
    # -q: only the failures
    assert p.stdout.strip().splitlines() == [
        ln for ln in p.stdout.strip().splitlines() if ln.startswith("FAIL")
    ]
    assert "no autopilot heartbeat" in p.stdout and "within 1 s" in p.stdout


def test_run_with_check_refuses_a_vehicle_that_fails_it(tmp_path):
    port = free_port()
    with Procs(tmp_path) as procs:
        procs.start("sitl", [sys.executable, "-m", "sitl", "--tilt-deg", "30", "--start-airborne", "--out",
                             f"udpout:127.0.0.1:{port}", "--duration", "120"])  # fmt: skip
        p = subprocess.run(
            [sys.executable, "-m", "companion", "run", "--check", "--connect", f"udpin:127.0.0.1:{port}"],
            env=env(), capture_output=True, text=True, timeout=60,
        )  # fmt: skip
    assert p.returncode == 2, p.stderr
    assert "check: FAIL  rangefinder" in p.stderr and "tilted 30.0 deg" in p.stderr
    assert p.stderr.strip().splitlines()[-1].endswith("the pre-flight check found a problem (see FAIL above)")
    assert "engaged" not in p.stderr  # it never started

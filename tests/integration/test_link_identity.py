"""`companion run` over UDP against SITL processes: which autopilot it takes, and a sensor orientation that
contradicts `[mission] tilt_deg`.

* two emulated autopilots (``sitl --sysid 1`` and ``--sysid 2``) on one port: without ``--sysid`` (auto)
  it takes neither, says so naming both and the flag; with ``--sysid 2`` it takes that one;
* a SITL whose rangefinder reports PITCH_270 (down) while ``tilt_deg`` is 45: ``run`` refuses with exit 2
  and one line naming both values and the setting, or with ``orientation_mismatch = "warn"`` says so and
  flies on.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.integration._procs import Procs, env, free_port

pytestmark = pytest.mark.integration


def _sitl(port: int, *args: str) -> list[str]:
    return [sys.executable, "-m", "sitl", "--out", f"udpout:127.0.0.1:{port}", "--duration", "120", *args]


def _run(port: int, *args: str, max_wall: float = 8.0, extra_env=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "companion", "run", "--connect", f"udpin:127.0.0.1:{port}",
         "--max-wall", str(max_wall), "--progress-s", "2", *args],
        env={**env(), **(extra_env or {})}, capture_output=True, text=True, timeout=90,
    )  # fmt: skip


def test_two_autopilots_on_one_link_auto_takes_neither_and_sysid_picks_one(tmp_path):
    port = free_port()
    with Procs(tmp_path) as procs:
        procs.start("one", _sitl(port, "--sysid", "1", "--start-airborne"))
        procs.start("two", _sitl(port, "--sysid", "2", "--flavor", "px4", "--start-airborne"))
        p = _run(port)
        err = p.stderr
        said = (
            "2 autopilots on the link: 1/1 (ARDUPILOTMEGA, QUADROTOR), 2/1 (PX4, QUADROTOR); not choosing "
            "one: set --sysid ([link] sysid) to one of 1, 2"
        )
        assert f"companion: waiting for the autopilot: {said}" in err, err
        line = f"[waiting_autopilot] t=- mode UNKNOWN flown 0.0 m cross-track - alt - clearance -; {said}"
        assert line in err, err
        assert "waiting_for_pilot" not in err and "engaged" not in err, err  # neither was taken
        p = _run(port, "--sysid", "2", "--stream-hz", "10")  # 10 Hz: light on a loaded machine
        assert "waiting_for_pilot: waiting for the pilot to switch to OFFBOARD" in p.stderr, p.stderr
        assert "autopilots on the link" not in p.stderr


def test_run_refuses_a_sensor_orientation_that_contradicts_tilt_deg_or_warns_by_the_setting(tmp_path):
    port = free_port()
    with Procs(tmp_path) as procs:
        procs.start("sitl", _sitl(port, "--orientation", "pitch270", "--start-airborne"))
        p = _run(port, max_wall=30.0)
        assert p.returncode == 2, p.stderr
        last = p.stderr.strip().splitlines()[-1]
        assert last == (
            "companion: refusing to fly: the rangefinder reports orientation 25: its beam is tilted 0.0 deg "
            "from down toward the nose (0.0 deg sideways), but [mission] tilt_deg = 45 (--tilt-deg); "
            '[ingest] orientation_mismatch = "refuse": set [ingest] tilt_override = true to fly tilt_deg, or '
            'orientation_mismatch = "warn" to fly the reported orientation'
        ), p.stderr
        assert "engaged" not in p.stderr
        p = _run(port, extra_env={"COMPANION_INGEST_ORIENTATION_MISMATCH": '"warn"'})
        assert "companion: warning: the rangefinder reports orientation 25" in p.stderr, p.stderr
        assert "flying the reported orientation" in p.stderr and p.returncode != 2
        p = _run(port, "--tilt-deg", "0")  # what it reports is what is configured: nothing said
        assert "rangefinder reports" not in p.stderr and p.returncode != 2, p.stderr


def test_a_contradicting_orientation_seen_in_flight_is_said_and_the_vehicle_never_dropped(tmp_path):
    port = free_port()
    with Procs(tmp_path) as procs:
        # airborne in GUIDED: the companion engages at once; 8 s in, the sensor starts reporting PITCH_270
        procs.start("sitl", _sitl(port, "--start-airborne", "--rf-fault", "wrong_orientation@8+999"))
        p = _run(port, "--distance", "1000", max_wall=25.0)
    err = p.stderr
    assert "engaged" in err, err
    said = next((ln for ln in err.splitlines() if "the rangefinder reports orientation 25" in ln), "")
    assert said.startswith("companion: warning: ") and "not stopping in flight" in said, err
    # engaged, or (on a loaded machine) holding for fresh data: commanding the vehicle either way
    assert "seen while engaged:" in said or "seen while stale:" in said, said
    assert p.returncode != 2 and "refusing to fly" not in err

"""The SITL's autopilot reboot mid-flight (``sitl.autopilot.reboot``): silence, motors off, a new boot."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import pytest

from companion.link.memory import pipe_pair
from companion.log.reader import read_json_topic
from sitl.autopilot import protocol as P
from sitl.autopilot.reboot import WATCHDOG_GAP_S, RebootSpecError, parse_reboot
from sitl.cli import main as sitl_main
from sitl.sim import SimConfig, Simulator

G = 9.81


def _flight(tmp_path, flavor: str, reboot: str = "1", **cfg):
    """An airborne start over flat ground (hovering, no setpoints), rebooted; every message by time."""
    a, b = pipe_pair()
    path = str(tmp_path / "truth.mcap")
    conf = SimConfig(flavor=flavor, terrain="flat", start_airborne=True, reboot=reboot, **cfg)
    sim = Simulator(conf, [a], truth_log_path=path)
    return sim, b, path


def _run(sim, b, seconds):
    got, vz = [], []
    for _ in range(int(round(seconds / 0.01))):
        sim.step_period()
        vz.append((sim.t, sim.truth.vz_up))
        while (m := b.recv_msg()) is not None:
            got.append((sim.t, m))
    return got, vz


def test_a_reboot_spec_is_t_plus_an_optional_gap():
    assert parse_reboot("12") == parse_reboot("12+0.3") and parse_reboot("12").gap_s == WATCHDOG_GAP_S
    assert parse_reboot(" 4.5+1 ").spec() == "4.5+1"
    for bad in ("", "0", "-1", "5+0", "5+", "x", "5+nan", "inf"):
        with pytest.raises(RebootSpecError, match="T\\[\\+D\\]"):
            parse_reboot(bad)


def test_a_bad_reboot_option_is_one_usage_line(capsys):
    with pytest.raises(SystemExit) as e:
        sitl_main(["--reboot-at", "5+0"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--reboot-at" in err and "Traceback" not in err


def test_ardupilot_goes_silent_with_the_motors_off_and_comes_back_armed_in_guided(tmp_path):
    sim, b, path = _flight(tmp_path, "ardupilot", "1+0.3")
    got, vz = _run(sim, b, 2.5)
    sim.close()
    # nothing at all goes out while the flight controller is in reset
    assert not [m for t, m in got if 1.0 + 1e-6 < t < 1.3 - 1e-6]
    # unpowered for 0.3 s: a free fall (planar thesis airframe, no drag) -- then the new boot brakes it
    v0 = next(v for t, v in vz if t >= 1.0 - 1e-9)
    v1 = next(v for t, v in vz if t >= 1.3 - 1e-9)
    assert v1 - v0 == pytest.approx(-G * 0.3, abs=0.15)
    assert abs(vz[-1][1]) < 1.0 and sim.truth.alt > 40.0 - 2.0  # held, not fallen
    # the new boot: time_boot_ms from the reset, armed in GUIDED (ArduPilot's watchdog restore)
    after = [(t, m) for t, m in got if t > 1.3 - 1e-6]
    stamped = [(t, m) for t, m in after if hasattr(m, "time_boot_ms")]
    assert stamped[0][1].time_boot_ms == pytest.approx(300, abs=15)
    # every stream, the rangefinder's too, counts from the reset (1 s of simulated time)
    assert {m.get_type() for _, m in stamped} >= {"ATTITUDE", "LOCAL_POSITION_NED", "DISTANCE_SENSOR"}
    assert all(abs(m.time_boot_ms - (t - 1.0) * 1000.0) <= 20 for t, m in stamped)
    hb = next(m for _, m in after if m.get_type() == "HEARTBEAT")
    assert hb.custom_mode == 4 and hb.base_mode & P.SAFETY_ARMED  # GUIDED, armed
    texts = [m.text for _, m in after if m.get_type() == "STATUSTEXT"]
    assert any("Watchdog reset" in x for x in texts), texts
    faults = read_json_topic(path, "/faults")
    assert [(round(r["t"], 2), r["phase"], r["kind"]) for r in faults] == [
        (1.0, "start", "reboot"),
        (1.3, "end", "reboot"),
    ]
    assert sim.stats["reboots"] == 1


def test_the_new_boot_streams_what_a_boot_streams_and_keeps_stored_parameters(tmp_path):
    sim, b, _ = _flight(tmp_path, "ardupilot", "0.5", streams_until_asked=True)
    b.write(b.mav.command_long_encode(1, 1, 511, 0, 32, 10000, 0, 0, 0, 0, 0).pack(b.mav))  # LPN 100 Hz
    b.write(b.mav.param_set_encode(1, 1, b"GUID_OPTIONS", 8, 2).pack(b.mav))
    got, _ = _run(sim, b, 1.5)
    before = {m.get_type() for t, m in got if t < 0.5}
    after = {m.get_type() for t, m in got if t > 0.8 + 1e-6}
    assert "LOCAL_POSITION_NED" in before and "LOCAL_POSITION_NED" not in after  # asked again or nothing
    assert "HEARTBEAT" in after
    assert sim.autopilot.params["GUID_OPTIONS"] == 8  # a PARAM_SET is stored: it survives the reset


def test_px4_comes_back_disarmed_in_its_boot_mode(tmp_path):
    sim, b, path = _flight(tmp_path, "px4", "1")
    got, _ = _run(sim, b, 2.5)
    sim.close()
    hb = [m for t, m in got if t > 1.0 + WATCHDOG_GAP_S and m.get_type() == "HEARTBEAT"]
    assert hb and not hb[0].base_mode & P.SAFETY_ARMED
    assert sim.mode_name == "POSCTL" and not sim.armed
    assert sim.truth.vz_up < -5.0  # nobody drives the motors: it falls (PX4 restores no armed state)

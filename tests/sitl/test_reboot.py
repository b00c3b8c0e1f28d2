"""The SITL's autopilot reboot mid-flight (``sitl.autopilot.reboot``): silence, motors off, a new boot."""

from __future__ import annotations

import math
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


def _pitch_target(sim, pitch: float) -> None:
    """A SET_ATTITUDE_TARGET of ``pitch`` (rad), level otherwise, thrust 0.5 (GUID_OPTIONS bit 3 clear:
    hold the climb rate at 0), handed to the autopilot in its own time."""
    q = (math.cos(pitch / 2.0), 0.0, math.sin(pitch / 2.0), 0.0)
    assert sim.autopilot.handle_attitude_target(sim.t - sim.boot_t, 0, q, 0.5)


@pytest.mark.parametrize("preset", ["thesis", "realistic"])
def test_ardupilot_follows_attitude_targets_after_a_watchdog_reset_taken_while_pitching(tmp_path, preset):
    # The reset comes while the vehicle pitches toward +0.15 rad (0.46 / 0.59 rad/s at the reset); the gap's
    # 0.3 s without torque keeps that rate. The new boot is sent -0.1 rad. Before the fix the thesis law's
    # derivative form started from the boot's error and kept it for good: it held +0.389 rad against the
    # -0.1 sent (realistic: +0.070 rad 1.5 s after the boot, -0.077 after 3 s, its angle stiffness slowly
    # taking the offset out); AttitudeController.boot starts the loop from the rate it finds.
    sim, b, _ = _flight(tmp_path, "ardupilot", "1+0.3", preset=preset)
    try:
        for _ in range(90):
            sim.step_period()
        for _ in range(10):  # 0.9 -> 1.0 s: a pitch step, the vehicle is rotating at the reset
            _pitch_target(sim, 0.15)
            sim.step_period()
        rate_at_reset = sim.truth.pitch_rate
        while sim.t < 1.3 + 1e-6:
            sim.step_period()
        assert sim.armed and sim.mode_name == "GUIDED"
        seen = []
        while sim.t < 4.3:
            _pitch_target(sim, -0.1)
            sim.step_period()
            seen.append((sim.t, sim.truth.pitch))
    finally:
        sim.close()
    print(f"{preset}: pitch rate at the reset {rate_at_reset:.2f} rad/s; pitch 1.5 s after the boot "
          f"{next(p for t, p in seen if t >= 2.8):.3f} rad, at the end {seen[-1][1]:.3f} rad")  # fmt: skip
    assert abs(rate_at_reset) > 0.2  # the case: rotating at the reset
    # settled on the target: the thesis law 1.5 s after the boot; the realistic one (its angle stiffness of
    # 1 1/s has a slow tail: the same step without a reset is -0.111 rad 1.5 s after it, -0.102 after 3 s)
    settled = 2.8 if preset == "thesis" else 3.8
    late = [p for t, p in seen if t >= settled]
    assert max(abs(p + 0.1) for p in late) < 0.01, late[:5]

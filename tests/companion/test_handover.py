"""Which hold the companion leaves the vehicle in (companion.handover): ArduCopter's LOITER only with a
pilot whose throttle stick holds it, BRAKE otherwise; PX4's AUTO.LOITER always."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from companion.handover import Pilot, loiter_climb_mps, throttle_control  # noqa: E402
from companion.link.encode import Flavor  # noqa: E402

# ArduCopter 4.7 SITL, read back (copter.parm): RC3 1000-2000 us, RC3_DZ 30, THR_DZ 100, PILOT_SPEED_UP 250,
# PILOT_SPEED_DN 0, FS_THR_ENABLE 1, FS_THR_VALUE 975
SITL = {"RCMAP_THROTTLE": 3, "RC3_MIN": 1000, "RC3_MAX": 2000, "RC3_DZ": 30, "RC3_REVERSED": 0, "THR_DZ": 100,
        "PILOT_SPEED_UP": 250, "PILOT_SPEED_DN": 0, "FS_THR_ENABLE": 1, "FS_THR_VALUE": 975}  # fmt: skip
P = {"MIN": 1000, "MAX": 2000, "DZ": 30, "REVERSED": 0, "THR_DZ": 100, "PILOT_SPEED_UP": 250,
     "PILOT_SPEED_DN": 0, "FS_THR_ENABLE": 1, "FS_THR_VALUE": 975}  # fmt: skip


def test_loiter_climb_rate_is_arducopters():
    # control_in = 1000 (pwm - 1030) / 970; mid stick (1500 us) = 484, dead band 384..584
    assert [throttle_control(pwm, P) for pwm in (1000, 1400, 1420, 1500, 2000)] == [0, 381, 402, 484, 1000]
    # PILOT_SPEED_DN 0: descends at PILOT_SPEED_UP, the 2.5 m/s the SITL landed at
    assert loiter_climb_mps(1000, P) == pytest.approx(-2.5)
    assert loiter_climb_mps(1500, P) == 0.0 == loiter_climb_mps(1420, P)
    assert loiter_climb_mps(1400, P) == pytest.approx(-2.5 * 3 / 384)  # 3 below the band's bottom
    assert loiter_climb_mps(2000, P) == pytest.approx(2.5)
    assert loiter_climb_mps(1000, {**P, "PILOT_SPEED_DN": 150}) == pytest.approx(-1.5)
    assert loiter_climb_mps(None, P) == 0.0  # no RC receiver ever seen
    assert loiter_climb_mps(950, P) == 0.0  # below FS_THR_VALUE: the radio failsafe


def _pilot(pwm, chancount=8, t=10.0):
    p = Pilot()
    for name, v in SITL.items():
        p.on_message(mavlink.MAVLink_param_value_message(name.encode(), v, 2, 300, 0), t)
    ch = [1500, 1500, pwm, 1500, 1800, 1000, 1000, 1800][:chancount] + [0] * (18 - chancount)
    p.on_message(mavlink.MAVLink_rc_channels_message(int(t * 1000), chancount, *ch, 255), t)
    return p


def test_brake_without_a_pilot_loiter_with_one_px4_its_hold():
    h = _pilot(1000).hold(Flavor.ARDUPILOT, 10.5)
    assert h.mode == "BRAKE" and "LOITER would descend at 2.5 m/s" in h.why, h
    assert _pilot(1500).hold(Flavor.ARDUPILOT, 10.5).mode == "LOITER"
    assert "climb at" in _pilot(1900).hold(Flavor.ARDUPILOT, 10.5).why
    assert "no RC input" in _pilot(1500, chancount=0).hold(Flavor.ARDUPILOT, 10.5).why
    assert "RC failsafe" in _pilot(900).hold(Flavor.ARDUPILOT, 10.5).why
    assert (
        "no RC_CHANNELS for 4.0 s" in _pilot(1500).hold(Flavor.ARDUPILOT, 14.0).why
    )  # stale: no pilot known
    assert Pilot().hold(Flavor.ARDUPILOT, 1.0).mode == "BRAKE"
    assert Pilot().hold(Flavor.PX4, 1.0).mode == "AUTO.LOITER" == _pilot(1000).hold(Flavor.PX4, 10.5).mode


def test_the_throttle_channel_follows_rcmap_throttle():
    p = Pilot()
    assert p.wanted() == ["RCMAP_THROTTLE"] and p.wanted() == []
    p.on_message(mavlink.MAVLink_param_value_message(b"RCMAP_THROTTLE", 2, 2, 300, 0), 1.0)
    assert set(p.wanted()) >= {"RC2_MIN", "RC2_MAX", "RC2_DZ", "RC2_REVERSED", "THR_DZ"}
    ch = [1500, 1000, 1500] + [0] * 15  # channel 2 at its minimum, channel 3 at mid
    p.on_message(mavlink.MAVLink_rc_channels_message(1000, 8, *ch, 255), 1.0)
    assert p.throttle_pwm() == 1000 and p.hold(Flavor.ARDUPILOT, 1.0).mode == "BRAKE"

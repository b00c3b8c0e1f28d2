"""The flavors where docs/conformance.md found them answering unlike the real autopilots, fixed: each test
states what real ArduCopter 4.7 SITL / PX4 1.17 SIH answered in that report (``python -m tools.conformance``)
and checks that the emulator now answers the same, over the in-memory MAVLink pipe."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import pytest

from tests.sitl.test_autopilot import Rig

SET_MESSAGE_INTERVAL = 511


@pytest.mark.parametrize(
    ("flavor", "result", "texts"),
    [
        ("ardupilot", 2, ["No ap_message for mavlink id (9999)"]),  # DENIED, with ArduCopter's text
        ("px4", 4, []),  # FAILED, no text
    ],
)
def test_message_interval_of_a_message_it_has_no_stream_for(flavor, result, texts):
    r = Rig(flavor=flavor)
    r.run(0.1)
    acks = r.cmd(SET_MESSAGE_INTERVAL, 9999, 50_000, wait=0.05)
    assert [a.result for a in acks] == [result]
    assert [t for t in r.texts() if "9999" in t] == texts
    # a message it streams is still accepted (MAV_RESULT_ACCEPTED) and streams at the asked 20 Hz
    assert [a.result for a in r.cmd(SET_MESSAGE_INTERVAL, 30, 50_000)] == [0]
    got = [m for m in r.run(1.0) if m.get_type() == "ATTITUDE"]
    assert len(got) == 20


REQUEST_MESSAGE, AUTOPILOT_VERSION = 512, 148
BYTEWISE = 16  # MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE


@pytest.mark.parametrize(
    ("flavor", "version", "bytewise"),
    [("ardupilot", (4, 7, 0, 0), 0), ("px4", (1, 17, 0, 64), BYTEWISE)],  # PX4 main: ALPHA (64)
)
def test_autopilot_version_says_how_integer_parameters_travel(flavor, version, bytewise):
    r = Rig(flavor=flavor)
    r.run(0.1)
    r.cmd(REQUEST_MESSAGE, AUTOPILOT_VERSION, wait=0.05)
    (av,) = [m for m in r.seen if m.get_type() == "AUTOPILOT_VERSION"]
    v = av.flight_sw_version
    assert (v >> 24, v >> 16 & 255, v >> 8 & 255, v & 255) == version
    assert av.capabilities & BYTEWISE == bytewise


def _param(r: Rig, name: str) -> float:
    r.c.param_request_read_send(1, 1, name.encode(), -1)
    (pv,) = [m for m in r.run(0.05) if m.get_type() == "PARAM_VALUE"]
    return pv.param_value


def test_px4_descent_limit_and_return_altitude_are_px4_1_17s():
    r = Rig(flavor="px4")
    r.run(0.1)
    assert (_param(r, "MPC_Z_VEL_MAX_DN"), _param(r, "RTL_RETURN_ALT")) == (1.5, 30.0)


@pytest.mark.parametrize("mode", [("RTL", 6), ("LAND", 9)])
def test_ardupilot_names_the_mode_it_will_not_arm_in(mode):
    name, number = mode
    r = Rig()
    r.run(1.1)  # the estimate is ready
    assert r.cmd(176, 1, number)[0].result == 0
    assert r.cmd(400, 1)[0].result == 4  # FAILED
    assert f"Arm: {name} mode not armable" in r.texts()


def test_px4_answers_a_mode_it_does_not_have_temporarily_rejected():
    r = Rig(flavor="px4")
    r.run(0.1)
    assert [a.result for a in r.cmd(176, 1, 15, 0)] == [0, 1]  # the receiver's ACCEPTED, then the verdict


def test_ardupilot_pilot_speed_and_angle_parameters_are_int16_and_descent_defaults_to_climb():
    r = Rig()
    r.run(0.1)
    got = {}
    for name in ("ANGLE_MAX", "PILOT_SPEED_UP", "PILOT_SPEED_DN", "WPNAV_ACCEL_Z"):
        r.c.param_request_read_send(1, 1, name.encode(), -1)
        (pv,) = [m for m in r.run(0.05) if m.get_type() == "PARAM_VALUE"]
        got[name] = (pv.param_type, pv.param_value)
    int16, real32 = 4, 9  # MAV_PARAM_TYPE
    assert [t for t, _ in got.values()] == [int16, int16, int16, real32]
    assert (got["PILOT_SPEED_UP"][1], got["PILOT_SPEED_DN"][1], got["WPNAV_ACCEL_Z"][1]) == (250, 0, 100)


def test_ardupilot_sends_its_own_timesync_request_every_10_s_unasked():
    r = Rig(flavor="ardupilot", streams_until_asked=True)
    got = [(m.tc1, m.ts1) for m in r.run(35.0) if m.get_type() == "TIMESYNC"]
    # requests (tc1 = 0) stamped with the autopilot's clock, a little over 10 s apart
    assert [tc1 for tc1, _ in got] == [0, 0, 0]
    stamps = [ts1 * 1e-9 for _, ts1 in got]
    assert 10.0 < stamps[0] <= 10.02
    gaps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    assert all(10.0 < g <= 10.02 for g in gaps)  # one 10 ms period late at most


def test_px4_streams_its_onboard_link_defaults_unasked():
    r = Rig(flavor="px4")
    got = r.run(2.0)
    names = ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "SYS_STATUS", "EXTENDED_SYS_STATE",
             "ALTITUDE", "SYSTEM_TIME", "HOME_POSITION")  # fmt: skip
    per_s = {k: sum(1 for m in got if m.get_type() == k) / 2.0 for k in names}
    # measured on PX4 1.17 SIH: 100, 30, 44-46 (50), 5, 5, 10, 1, 0.5 Hz; here in whole 10 ms periods (30 Hz:
    # every 3rd period)
    assert per_s == {"ATTITUDE": 100, "LOCAL_POSITION_NED": 33.5, "GLOBAL_POSITION_INT": 50,
                     "SYS_STATUS": 5, "EXTENDED_SYS_STATE": 5, "ALTITUDE": 10, "SYSTEM_TIME": 1,
                     "HOME_POSITION": 0.5}  # fmt: skip
    # and its TIMESYNC requests (tc1 = 0) at 10 Hz: here every 11th period, > 0.1 s apart
    sync = [m for m in got if m.get_type() == "TIMESYNC"]
    assert {m.tc1 for m in sync} == {0} and len(sync) == 18


def test_ardupilot_take_off_accelerates_at_wpnav_accel_z_to_wpnav_speed_up():
    # ArduCopter 4.7 SITL: NAV_TAKEOFF to 20 m in GUIDED reached 19.5 m after 10.9 s, never above 2.5 m/s
    r = Rig(preset="realistic", physics="full")
    r.run(1.1)
    assert r.cmd(176, 1, 4)[0].result == 0
    assert r.cmd(400, 1)[0].result == 0
    assert r.cmd(22, 0, 0, 0, 0, 0, 0, 20.0)[0].result == 0
    t0, fastest, reached = r.sim.t, 0.0, None
    while r.sim.t - t0 < 15.0:
        r.run(0.1)
        fastest = max(fastest, r.tr.vz_up)
        if reached is None and r.tr.alt >= 19.5:
            reached = r.sim.t - t0
    # 1 m/s^2 to 2.5 m/s, 2.5 m/s, braking at 1 m/s^2: 10.5 s to 20 m for the reference
    assert 9.5 <= reached <= 11.5
    assert fastest <= 2.5 * 1.1
    assert r.tr.alt == pytest.approx(20.0, abs=0.3)

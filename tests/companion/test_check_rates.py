"""`companion check` judges each stream against what its source gives (in-memory, autopilot time).

The scripted autopilot advances 5 ms of its time whenever the check waits for input (the link's
``select``), and the check's clock is the autopilot's: the rates measured are exact, whatever the
machine's speed.
"""

from __future__ import annotations

import pytest

from companion.check import FAIL, OK, WARN, run_check
from companion.config import load_config
from companion.link.memory import PipeEnd, pipe_pair
from tests.companion.scripted import ScriptedAutopilot, mavlink

DS = mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR
STATE = (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED)


class CappedAutopilot(ScriptedAutopilot):
    """Streams at most ``sensor_hz`` of DISTANCE_SENSOR (the rangefinder's own rate, as PX4 SIH's 50 Hz)
    and ``state_hz`` of the state streams (a rate cap), whatever SET_MESSAGE_INTERVAL asks."""

    def __init__(self, mav, sensor_hz: float, state_hz: float = 1000.0, **kw):
        super().__init__(mav, **kw)
        self.caps = {DS: sensor_hz, **{m: state_hz for m in STATE}}

    def _on_command_long(self, msg) -> None:
        super()._on_command_long(msg)
        for mid, hz in self.caps.items():
            if mid in self.intervals:
                self.intervals[mid] = max(self.intervals[mid], 1.0 / hz)


class WaitingEnd(PipeEnd):
    """The companion's end: waiting for input (``select``) is the autopilot's time passing."""

    def __init__(self, autopilot: ScriptedAutopilot):
        super().__init__("pipe:b", 1, 191)
        self.fd = -1  # not a descriptor: the check waits through select()
        self.autopilot = autopilot

    def select(self, timeout) -> bool:
        self.autopilot.step(0.005)
        return True


def check(sensor_hz: float, state_hz: float = 1000.0, speed: float = 10.0):
    a, _ = pipe_pair()
    ap = CappedAutopilot(a, sensor_hz, state_hz, flavor="px4", alt=20.0, t0=5.0)
    b = WaitingEnd(ap)
    a.peer, b.peer = b, a
    cfg = load_config(None, {"mission": {"speed_mps": speed}, "link": {"sysid": 1}})
    report = run_check(cfg, timeout_s=5.0, sample_s=3.0, clock=lambda: ap.t, conn=b)
    streams = {i.text.split()[0]: i for i in report.items if i.name == "streams"}
    return report, streams


def test_a_50_hz_rangefinder_on_a_100_hz_link_is_ready_to_fly():
    report, streams = check(sensor_hz=50.0)
    assert report.rates_hz["ATTITUDE"] == pytest.approx(100.0, abs=0.5)
    assert report.rates_hz["LOCAL_POSITION_NED"] == pytest.approx(100.0, abs=0.5)
    assert report.rates_hz["DISTANCE_SENSOR"] == pytest.approx(50.0, abs=0.5)
    ds = streams["DISTANCE_SENSOR"]
    # the old check failed it as "link too slow"; its own rate, 10 m/s / 50 Hz = 0.20 m between readings
    assert ds.status == OK, ds.text
    assert "at 50.0 Hz (the rangefinder's own rate; asked 100 Hz)" in ds.text
    assert "0.20 m apart at 10 m/s" in ds.text
    assert report.ok, report.text()


def test_a_slow_rangefinder_warns_with_the_speed_that_keeps_the_map_whole_and_a_too_slow_one_fails():
    report, streams = check(sensor_hz=10.0)  # 1.0 m between readings at 10 m/s: more than fill_gap_m 0.5
    ds = streams["DISTANCE_SENSOR"]
    assert ds.status == WARN and "1.00 m apart at 10 m/s" in ds.text and "fly at most 5.0 m/s" in ds.text
    assert report.ok
    report, streams = check(sensor_hz=0.8)  # a reading every 1.25 s: past the filter's 1 s timeout
    ds = streams["DISTANCE_SENSOR"]
    assert ds.status == FAIL and "every 1.25 s" in ds.text and "timeout_s 1 s" in ds.text
    assert not report.ok


def test_state_streams_slower_than_asked_are_the_link():
    report, streams = check(sensor_hz=50.0, state_hz=50.0)
    att = streams["ATTITUDE"]
    assert att.status == FAIL and "ATTITUDE at 50.0 Hz (asked 100 Hz) (link too slow" in att.text
    ds = streams["DISTANCE_SENSOR"]
    assert "the link may limit it too" in ds.text and ds.status == OK
    assert not report.ok

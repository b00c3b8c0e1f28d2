"""The serial byte budget: frame sizes from pymavlink's message definitions, the rate that fits."""

import pytest

from companion.linkbudget import budget, frame_bytes, is_serial


def test_frame_sizes_are_mavlink2_header_payload_crc():
    # payload sizes from common.xml (DISTANCE_SENSOR with its extensions) + 10 header + 2 CRC
    assert frame_bytes("ATTITUDE") == 28 + 12
    assert frame_bytes("LOCAL_POSITION_NED") == 28 + 12
    assert frame_bytes("DISTANCE_SENSOR") == 39 + 12
    assert frame_bytes("SET_ATTITUDE_TARGET") == 39 + 12
    assert frame_bytes("SET_POSITION_TARGET_LOCAL_NED") == 53 + 12
    assert frame_bytes("HEARTBEAT", signed=True) == 9 + 12 + 13


@pytest.mark.parametrize(
    ("baud", "hz", "fits", "max_hz"),
    [(57600, 100, False, 34), (57600, 30, True, 34), (115200, 100, False, 69), (921600, 100, True, 562)],
)
def test_budget(baud, hz, fits, max_hz):
    b = budget(baud, hz)
    assert b.capacity == baud / 10
    # 100 Hz of the three streams: 100 x 131 B + heartbeat 21 + 2 x 14 B of EXTENDED_SYS_STATE + 54 B of
    # RC_CHANNELS
    assert b.need_in == pytest.approx(hz * 131 + 21 + 28 + 54)
    assert b.fits is fits and b.max_stream_hz == max_hz
    assert budget(baud, max_hz).fits and not budget(baud, max_hz + 1).fits


def test_is_serial():
    assert is_serial("/dev/ttyAMA0") and is_serial("/dev/pts/3") and is_serial("COM3")
    for net in ("udpin:0.0.0.0:14550", "tcp:127.0.0.1:5760", "tcpin:0.0.0.0:5760", "udpout:1.2.3.4:1"):
        assert not is_serial(net)


def _watch(seconds: float, att_hz, ds_hz, w=None):
    """RateWatch fed ``seconds`` of autopilot time at 1 kHz ticks; ``att_hz(t)`` / ``ds_hz(t)``: the rate of
    the state streams / DISTANCE_SENSOR at time t. Returns [(t, text)]."""
    from companion.linkbudget import RateWatch

    w = w or RateWatch(100.0, window_s=2.0, repeat_s=30.0)
    counts = {"ATTITUDE": 0, "LOCAL_POSITION_NED": 0, "DISTANCE_SENSOR": 0}
    acc = {"state": 0.0, "ds": 0.0}
    said = []
    for k in range(1, int(seconds * 1000) + 1):
        t = k / 1000
        acc["state"] += att_hz(t) / 1000
        acc["ds"] += ds_hz(t) / 1000
        while acc["state"] >= 1.0 - 1e-9:
            acc["state"] -= 1.0
            counts["ATTITUDE"] += 1
            counts["LOCAL_POSITION_NED"] += 1
        while acc["ds"] >= 1.0 - 1e-9:
            acc["ds"] -= 1.0
            counts["DISTANCE_SENSOR"] += 1
        said += [(t, s) for s in w.update(t, counts)]
    return said, w, counts


def test_rate_watch_a_50_hz_rangefinder_on_a_100_hz_link_is_no_fault():
    # PX4 SIH: DISTANCE_SENSOR at 50 Hz whatever is asked, the state streams at the 100 asked. The old
    # watch said "link too slow: DISTANCE_SENSOR at 50.0 Hz" every 30 s.
    said, w, _ = _watch(70.0, lambda t: 100.0, lambda t: 50.0)
    assert said == []
    assert w.sensor_best_hz == pytest.approx(50.0, abs=0.5)


def test_rate_watch_state_streams_below_the_asked_rate_are_the_link():
    said, _, _ = _watch(10.0, lambda t: 30.0, lambda t: 30.0)
    texts = [s for _, s in said]
    assert len(texts) == 2  # ATTITUDE and LOCAL_POSITION_NED, once each in repeat_s; no sensor warning
    assert texts[0].startswith("link too slow: ATTITUDE at ") and "of the 100 Hz asked" in texts[0]
    assert texts[1].startswith("link too slow: LOCAL_POSITION_NED at ")
    assert float(texts[0].split(" at ")[1].split()[0]) == pytest.approx(30.0, abs=0.5)
    assert said[0][0] == pytest.approx(2.0, abs=0.01)


def test_rate_watch_a_rangefinder_slower_than_it_was_is_the_sensor():
    # 50 Hz for 10 s, then 20 Hz: below 0.8 x its own 50 Hz; the state streams stay at 100 Hz
    said, w, counts = _watch(45.0, lambda t: 100.0, lambda t: 50.0 if t < 10.0 else 20.0)
    assert len(said) == 2  # at the first window after the drop, again repeat_s (30 s) later
    (t1, text), (t2, _) = said
    assert 10.0 < t1 <= 14.0 and t2 - t1 == pytest.approx(30.0, abs=2.1)
    assert text.startswith("rangefinder slowed: DISTANCE_SENSOR at ") and "it gave 50.0 Hz" in text
    assert float(text.split(" at ")[1].split()[0]) == pytest.approx(20.0, abs=0.5)
    # a re-initialised pipeline (counts back to 0) restarts the window instead of a negative rate
    assert w.update(45.5, {"ATTITUDE": 0, "LOCAL_POSITION_NED": 0, "DISTANCE_SENSOR": 0}) == []
    assert w.update(None, counts) == []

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


def test_rate_watch_says_when_a_stream_arrives_slower_than_asked():
    from companion.linkbudget import RateWatch

    w = RateWatch(100.0, window_s=2.0, repeat_s=30.0)
    counts = {"ATTITUDE": 0, "LOCAL_POSITION_NED": 0, "DISTANCE_SENSOR": 0}
    said = []
    for k in range(1, 1001):  # 10 s at 100 Hz of autopilot time; DISTANCE_SENSOR at 30 Hz
        counts["ATTITUDE"] += 1
        counts["LOCAL_POSITION_NED"] += 1
        if k % 10 < 3:
            counts["DISTANCE_SENSOR"] += 1
        said += [(k / 100, s) for s in w.update(k / 100, counts)]
    assert len(said) == 1  # once, then quiet for repeat_s
    t, text = said[0]
    assert t == pytest.approx(2.0, abs=0.03) and text.startswith("link too slow: DISTANCE_SENSOR at ")
    assert float(text.split(" at ")[1].split()[0]) == pytest.approx(30.0, abs=0.5) and "of the 100 Hz" in text
    # a re-initialised pipeline (counts back to 0) restarts the window instead of a negative rate
    assert w.update(10.5, {"ATTITUDE": 0, "LOCAL_POSITION_NED": 0, "DISTANCE_SENSOR": 0}) == []
    assert w.update(None, counts) == []

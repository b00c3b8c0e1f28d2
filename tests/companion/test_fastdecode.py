"""The companion's fast path for the control streams decodes bit for bit what pymavlink's parser decodes."""

from __future__ import annotations

import os
import random

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from companion.link.connection import FAST_IDS, Connection
from companion.link.fastdecode import fast_decode
from companion.link.memory import pipe_pair


def _streams(mav, rng: random.Random):
    u = rng.uniform
    for k in range(300):
        zero = k % 3 == 0  # trailing fields zero: MAVLink 2 truncates the payload
        yield mav.attitude_encode(
            rng.randrange(2**32), u(-3, 3), u(-1.5, 1.5), u(-3, 3), 0.0 if zero else u(-5, 5),
            0.0 if zero else u(-5, 5), 0.0 if zero else u(-5, 5),
        )  # fmt: skip
        yield mav.local_position_ned_encode(
            rng.randrange(2**32), u(-1e4, 1e4), u(-1e4, 1e4), u(-500, 10), u(-30, 30), u(-30, 30),
            0.0 if zero else u(-10, 10),
        )  # fmt: skip
        q = [0.0] * 4 if zero else [u(-1, 1) for _ in range(4)]
        yield mav.distance_sensor_encode(
            rng.randrange(2**32), 10, 4000, rng.randrange(65536), rng.choice((0, 1, 4)), rng.randrange(256),
            rng.choice((25, 39, 0, 100)), 0, 0.0 if zero else u(0, 1), 0.0 if zero else u(0, 1), q,
            0 if zero else rng.randrange(101),
        )  # fmt: skip


def test_fast_decode_equals_pymavlink_for_random_control_streams():
    rng = random.Random(11)
    tx = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    ref = mavutil.mavlink.MAVLink(None)
    ref.robust_parsing = True
    fast = mavutil.mavlink.MAVLink(None)
    n = 0
    for msg in _streams(tx, rng):
        data = msg.pack(tx)
        tx.seq = (tx.seq + 1) % 256
        (want,) = ref.parse_buffer(data)
        got = fast_decode(fast, data, FAST_IDS)
        assert got is not None and got.get_type() == want.get_type()
        assert got.to_dict() == want.to_dict()
        assert (got.get_seq(), got.get_srcSystem(), got.get_srcComponent()) == (want.get_seq(), 1, 1)
        assert bytes(got.get_msgbuf()) == bytes(want.get_msgbuf()) and got.get_crc() == want.get_crc()
        n += 1
    assert n == 900 and fast.total_packets_received == 900


def test_the_connection_reads_fast_and_parsed_datagrams_alike_in_order():
    """A pipe carrying the streams (fast path), a heartbeat and a two-frame datagram (the parser): the
    same messages, in order, as a plain pymavlink parse; the link's bookkeeping (messages, counters) too."""
    a, b = pipe_pair()
    conn = Connection(b)
    rng = random.Random(5)
    wire = b""
    for msg in list(_streams(a.mav, rng))[:30]:
        a.mav.send(msg)
        wire += bytes(msg.get_msgbuf())
    hb = a.mav.heartbeat_encode(2, 3, 0, 0, 4)
    two = a.mav.attitude_encode(7, 0.1, 0.2, 0.3, 0, 0, 0)
    data = hb.pack(a.mav) + two.pack(a.mav)
    a.write(data)  # one datagram, two frames: pymavlink's parser
    wire += data
    ref = mavutil.mavlink.MAVLink(None)
    want = ref.parse_buffer(wire)
    got = list(conn.receive(1000))
    assert [m.get_type() for m in got] == [m.get_type() for m in want] and len(got) == 32
    assert [m.to_dict() for m in got] == [m.to_dict() for m in want]
    assert [bytes(m.get_msgbuf()) for m in got] == [bytes(m.get_msgbuf()) for m in want]
    assert conn.counters["in"] == 32 and conn.counters["bad_data"] == 0
    # post_message ran for the fast ones too: pymavlink's latest-message table
    assert conn.mav.messages["DISTANCE_SENSOR"].to_dict() == want[29].to_dict()


def test_fast_decode_frames_equals_pymavlink_for_random_multi_frame_datagrams():
    """A period's streams in one datagram (as the SITL and an autopilot's 100 Hz period send them): 1-5
    frames back to back, the same messages as pymavlink's parser, in order, counted alike; a datagram
    with any frame it does not take (another message, a bad CRC, cut short, garbage after) is None and
    counts nothing (pymavlink's parser gets all of it)."""
    from companion.link.fastdecode import fast_decode_frames

    rng = random.Random(23)
    tx = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    ref = mavutil.mavlink.MAVLink(None)
    ref.robust_parsing = True
    fast = mavutil.mavlink.MAVLink(None)
    msgs = list(_streams(tx, rng))
    frames = []
    for msg in msgs:
        frames.append(msg.pack(tx))
        tx.seq = (tx.seq + 1) % 256
    i = n = 0
    while i < len(frames):
        k = rng.randint(1, 5)
        data = b"".join(frames[i : i + k])
        i += k
        want = ref.parse_buffer(data)
        got = fast_decode_frames(fast, data, FAST_IDS)
        assert got is not None and len(got) == len(want) == min(k, len(frames) - i + k)
        for g, w in zip(got, want, strict=True):
            assert g.get_type() == w.get_type() and g.to_dict() == w.to_dict()
            assert (g.get_seq(), g.get_srcSystem(), g.get_srcComponent()) == (w.get_seq(), 1, 1)
            assert bytes(g.get_msgbuf()) == bytes(w.get_msgbuf()) and g.get_crc() == w.get_crc()
        n += len(got)
    assert n == 900 and fast.total_packets_received == ref.total_packets_received == 900
    assert fast.total_bytes_received == ref.total_bytes_received
    before = (fast.total_packets_received, fast.total_bytes_received)
    a, b = frames[0], frames[1]
    bad = bytearray(b)
    bad[-1] ^= 0x55
    hb = tx.heartbeat_encode(2, 3, 0, 0, 4).pack(tx)
    for data in (a + bytes(bad), a + hb, hb + a, a + b[:-1], a + b + b"\x00", a[:11], b""):
        assert fast_decode_frames(fast, data, FAST_IDS) is None
    assert (fast.total_packets_received, fast.total_bytes_received) == before

"""Datagram links (UDP, the in-memory pipe) parse each datagram on its own: garbage cannot swallow telemetry.

pymavlink's parser keeps an unfinished frame across reads, which a byte stream (serial, TCP) needs. On a
datagram link a frame never spans two datagrams, so a garbage datagram that looks like the start of a
long frame would otherwise eat the real frames of the datagrams after it.
"""

import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from companion.link.connection import Connection, is_datagram_link  # noqa: E402
from companion.link.memory import PipeEnd, pipe_pair  # noqa: E402
from sitl.linkfaults import LinkFaults, inject  # noqa: E402

M = mavutil.mavlink


def attitude_frame(end, ms: int) -> bytes:
    return M.MAVLink_attitude_message(ms, 0.1, 0, 0, 0, 0, 0).pack(end.mav)


def test_twenty_garbage_datagrams_per_10_ms_leave_the_real_telemetry_readable():
    a, b = pipe_pair()
    now = [0.0]
    faults = inject(b, LinkFaults.parse("garbage=1,garbage_n=20"), lambda: now[0], "downlink")
    conn = Connection(b, clock=lambda: now[0])
    sent, got = 500, []
    for i in range(sent):  # one ATTITUDE per 10 ms, each behind a burst of 20 garbage datagrams
        a.mav.attitude_send(10 * i, 0.1, 0, 0, 0, 0, 0)
        got += [m.time_boot_ms for m in conn.receive(10_000) if m.get_type() == "ATTITUDE"]
        now[0] += 0.01
    assert faults.counts["garbage"] == 20 * sent
    assert len(got) / sent >= 0.95 and got == sorted(got)  # parsed as a stream: 25 % of them
    assert conn.counters["bad_data"] >= faults.counts["garbage"] // 2  # the garbage is counted


def test_a_frame_is_never_assembled_across_datagrams_but_is_across_stream_reads():
    frame = attitude_frame(pipe_pair()[0], 1234)
    a, b = pipe_pair()
    conn = Connection(b, clock=lambda: 0.0)
    a.write(frame[:10])  # a frame cut in two datagrams: neither is a frame
    a.write(frame[10:])
    a.write(frame)
    got = [m.get_type() for m in conn.receive(100)]
    assert got == ["ATTITUDE"] and conn.counters["bad_data"] == 2

    class StreamEnd(PipeEnd):  # the same bytes as reads of a byte stream (serial, TCP)
        datagrams = False

    a, s = StreamEnd("a"), StreamEnd("s")
    a.peer, s.peer = s, a
    conn = Connection(s, clock=lambda: 0.0)
    a.write(frame[:10])
    a.write(frame[10:])
    assert [(m.get_type(), m.time_boot_ms) for m in conn.receive(100)] == [("ATTITUDE", 1234)]


def test_several_frames_in_one_datagram_are_all_read_and_a_limit_keeps_the_rest():
    a, b = pipe_pair()
    conn = Connection(b, clock=lambda: 0.0)
    a.write(b"".join(attitude_frame(a, ms) for ms in (1, 2, 3)) + b"\xfd\x40\x00")  # + a cut header
    first = [m.time_boot_ms for m in conn.receive(2)]
    rest = [m.time_boot_ms for m in conn.receive(100)]
    assert (first, rest) == ([1, 2], [3]) and conn.counters["bad_data"] == 1 and conn.counters["in"] == 3


def test_udp_and_the_pipe_are_datagram_links():
    udp = mavutil.mavlink_connection("udpin:127.0.0.1:0")
    try:
        assert is_datagram_link(udp) and is_datagram_link(pipe_pair()[1])
    finally:
        udp.close()

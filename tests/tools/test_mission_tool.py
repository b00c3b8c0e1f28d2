"""tools.mission: the lawnmower's geometry and items, the metrics on a known track, bad input -> exit 2."""

from __future__ import annotations

import math

import pytest

from sitl.autopilot.geo import HOME_LAT_DEG, HOME_LON_DEG, global_to_local
from tools.mission import lawnmower, lawnmower_pattern, main, pattern_metrics


def test_lawnmower_lines_at_a_heading_and_their_items():
    p = lawnmower_pattern(4, 30.0, 10.0, 100.0, 5.0, 7.0, terrain=True)
    h = math.radians(30.0)
    for k, (a, b) in enumerate(p.lines):
        # line k: 10 k m to the right of the heading (NED: right of (cos h, sin h) is (-sin h, cos h))
        off = (a[0] + b[0]) / 2 * -math.sin(h) + (a[1] + b[1]) / 2 * math.cos(h)
        assert off == pytest.approx(10.0 * k)
        assert math.hypot(b[0] - a[0], b[1] - a[1]) == pytest.approx(100.0)
        along = (b[0] - a[0]) * math.cos(h) + (b[1] - a[1]) * math.sin(h)
        assert along == pytest.approx(100.0 if k % 2 == 0 else -100.0)  # flown alternately
    assert len(p.corners) == 6
    items = lawnmower(HOME_LAT_DEG, HOME_LON_DEG, p)
    assert [i.command for i in items] == [22, 178] + [16] * 8 + [20]
    assert items[1].param2 == 7.0 and items[-1].frame == 2  # the speed; RTL in MAV_FRAME_MISSION
    assert {i.frame for i in items[2:-1]} == {11}  # GLOBAL_TERRAIN_ALT_INT
    n, e = global_to_local(items[3].lat, items[3].lon)  # the first line's end
    assert (n, e) == pytest.approx(p.lines[0][1], abs=1e-6)


def test_metrics_of_a_known_track():
    p = lawnmower_pattern(2, 0.0, 10.0, 100.0, 10.0, 5.0)
    # line 0 flown 0.3 m to the right, 0.2 m high, to 2 m before its end, then the corner passed 1 m inside
    # it (1.41 m from the waypoint); line 1 exactly
    track = (
        [(s, 0.3, 10.2) for s in range(0, 99)]
        + [(99.0, 1.0, 10.0)]
        + [(s, 10.0, 10.0) for s in range(100, -1, -1)]
    )
    m = pattern_metrics(track, p, [1, 2])
    assert m["lines"][0]["cross_track_rms_m"] == pytest.approx(0.3)
    assert m["lines"][0]["height_rms_m"] == pytest.approx(0.2)
    assert m["lines"][1]["cross_track_rms_m"] == pytest.approx(0.0)
    assert m["lines"][0]["samples"] == 81  # 10 m trimmed at each end
    assert m["reached"] == [1, 2]
    assert m["reached"] == [1, 2]
    assert m["corner_cuts_m"] == pytest.approx([math.hypot(1.0, 1.0), 0.0])


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--lines", "0"], "lines must be > 0"),
        (["--speed", "nan"], "speed_mps must be > 0"),
        (["--file", "/nonexistent.plan"], "cannot read"),
    ],
)
def test_bad_input_is_a_one_line_error_and_exit_2(capsys, argv, needle):
    assert main(["--connect", "udpin:127.0.0.1:9", *argv]) == 2  # refused before connecting
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err


def test_a_slow_reader_judges_the_disarm_at_the_sample_it_reads_not_at_the_newest_drained():
    # the drain pulls in everything the socket holds: on a loaded machine the landing's disarmed HEARTBEAT
    # arrives with many positions still unread -- judged from it, the recording stopped there and the last
    # lines had no samples (seen in a fresh-clone make test at load 11: lines 5 and 6 empty)
    from pymavlink.dialects.v20 import common as mav

    from tools.mission import Gcs

    def hb(armed: bool):
        return mav.MAVLink_heartbeat_message(2, 3, 128 | 1 if armed else 1, 4, 4, 3)

    def pos(n: int):
        return mav.MAVLink_global_position_int_message(n, 0, 0, 0, 0, 0, 0, 0, 0)

    burst = [hb(True), pos(1), pos(2), hb(True), pos(3), pos(4), hb(False), pos(5)]

    class Link:
        def recv_msg(self):
            return burst.pop(0) if burst else None

    gcs = Gcs(Link(), pump=lambda: 0.01)
    assert gcs.wait(("GLOBAL_POSITION_INT",), 1.0).time_boot_ms == 1
    assert len(gcs.messages("HEARTBEAT")) == 3  # all drained at once, the disarm among them
    assert [bool(m.base_mode & 128) for m in gcs.messages("HEARTBEAT", seen_only=True)] == [True]
    assert gcs.wait(("GLOBAL_POSITION_INT",), 1.0).time_boot_ms == 2
    assert gcs.wait(("GLOBAL_POSITION_INT",), 1.0).time_boot_ms == 3
    assert [bool(m.base_mode & 128) for m in gcs.messages("HEARTBEAT", seen_only=True)] == [True, True]
    assert gcs.wait(("GLOBAL_POSITION_INT",), 1.0).time_boot_ms == 4
    assert gcs.wait(("GLOBAL_POSITION_INT",), 1.0).time_boot_ms == 5
    assert not gcs.messages("HEARTBEAT", seen_only=True)[-1].base_mode & 128  # now it has landed

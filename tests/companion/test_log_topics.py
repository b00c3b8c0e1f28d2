"""companion.log.topics.CompanionLog: deferred writing keeps every record, in order, and stays bounded."""

from __future__ import annotations

import math

import numpy as np

from companion.link import encode
from companion.log.reader import read_json_topic, read_log
from companion.log.topics import CompanionLog

mavlink = encode.mavlink


def _attitude(ms: int):
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    msg = mavlink.MAVLink_attitude_message(ms, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0)
    msg.pack(mav)  # a received message has its bytes
    return msg


def test_records_wait_for_flush_and_keep_their_order(tmp_path):
    log = CompanionLog(tmp_path / "c.mcap")
    log.write("/events", 1.0, {"source": "test", "text": "first"})
    log.mavlink("in", 1.5, _attitude(1500), n_in=7)
    log.write("/events", 2.0, {"source": "test", "text": "second"})
    assert len(log._pending) == 3  # nothing encoded yet: the answer to the autopilot goes out first
    log.flush()
    assert log._pending == []
    log.write("/events", 3.0, {"source": "test", "text": "third"})
    log.close()  # flushes what is left
    msgs = read_log(tmp_path / "c.mcap", ["/events", "/mavlink/in"]).messages
    assert [(topic, t) for topic, t, _ in msgs] == [
        ("/events", 1.0),
        ("/mavlink/in", 1.5),
        ("/events", 2.0),
        ("/events", 3.0),
    ]
    att = read_json_topic(tmp_path / "c.mcap", "/mavlink/in")[0]
    assert att["type"] == "ATTITUDE" and att["n_in"] == 7
    assert att["fields"]["time_boot_ms"] == 1500 and math.isclose(att["fields"]["pitch"], -0.2, rel_tol=1e-6)


def test_pending_records_are_bounded(tmp_path):
    log = CompanionLog(tmp_path / "c.mcap")
    for i in range(3 * CompanionLog.MAX_PENDING + 5):
        log.write("/events", i * 0.01, {"source": "test", "text": str(i)})
        assert len(log._pending) < CompanionLog.MAX_PENDING
    log.close()
    rows = read_json_topic(tmp_path / "c.mcap", "/events")
    assert [r["text"] for r in rows] == [str(i) for i in range(3 * CompanionLog.MAX_PENDING + 5)]


def test_non_json_values_are_converted_not_lost(tmp_path):
    log = CompanionLog(tmp_path / "c.mcap")
    log.write("/plan", 1.0, {"alt_ref": float("nan"), "climb_ref": np.float64(0.5), "x": np.int64(3),
                             "s": np.array([1.0, 2.0]), "alt": [math.inf, 41.0]})  # fmt: skip
    log.close()
    row = read_json_topic(tmp_path / "c.mcap", "/plan")[0]
    row.pop("_t")  # the reader adds the log time
    assert row == {"t": 1.0, "alt_ref": None, "climb_ref": 0.5, "x": 3, "s": [1.0, 2.0], "alt": [None, 41.0]}


def test_log_survives_a_frame_of_an_unknown_message_id(tmp_path):
    """pymavlink hands a frame of an id outside its dialect over as MAVLink_unknown with a bytearray
    field (real PX4 sends ids 8, 380, 410, 411): logging it must not raise out of the loop."""
    import json

    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from companion.log.mcap_log import jsonable

    unknown = mavlink.MAVLink_unknown(410, bytearray(b"\x01\x02\xff"))
    row = jsonable(unknown.to_dict())
    assert row["data"] == [1, 2, 255]
    json.dumps(row)  # plain JSON now
    assert jsonable(object.__new__(type("Odd", (), {}))).startswith("<")

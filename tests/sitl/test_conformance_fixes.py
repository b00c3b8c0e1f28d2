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

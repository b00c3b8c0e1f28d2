"""The companion's take-off progress check against the SITL's PX4 flavor fed a mask PX4 refuses.

Real PX4 1.17 with 0x0DD3 (vx without vy) logged "invalid setpoints" and the vehicle sat on the ground
while the companion, armed in OFFBOARD, streamed its take-off setpoint for its whole time budget. The
check hands the vehicle back (AUTO.LAND) after ``[mission] takeoff_check_s`` and ends with an error."""

from __future__ import annotations

import pytest

from companion.config import load_config
from tools.fly import Scenario, fly, sim_timeout_s

pytestmark = pytest.mark.loopback


def test_a_refused_takeoff_setpoint_is_handed_back_to_the_autopilot(tmp_path, monkeypatch):
    from companion.link import encode

    monkeypatch.setattr(encode, "MASK_POS_VEL_YAW", 0x0DD3)
    scn = Scenario(flavor="px4", mode="position", log_messages=False)
    res = fly(scn, out_dir=tmp_path, companion_topics=("/events",))
    check_s = load_config(None, {}).mission.takeoff_check_s
    assert res.status.startswith("error: take-off not flown: armed in OFFBOARD for"), res.status
    assert "handed back to the autopilot (AUTO.LAND)" in res.status
    assert max(r["alt"] for r in res.truth_rows) < 0.1  # it never left the ground
    # ended about takeoff_check_s after arming, not at the end of the flight's simulated budget
    assert res.sim_s < check_s + 10.0 < sim_timeout_s(scn)
    texts = [e["text"] for e in res.extra["topics"]["/events"]]
    assert any("asking for AUTO.LAND" in t for t in texts), texts

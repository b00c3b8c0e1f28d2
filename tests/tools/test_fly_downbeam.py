"""A downward beam (tilt 0) still follows falling ground: emulator flights in both output modes.

The ground is flat to 30 m, falls 15 m over the next 60 m (0.25 m/m: 1.25 m/s at 5 m/s, inside the 1.5 m/s
descent limit the emulated ArduPilot's PILOT_SPEED_DN sets), then is flat again. The beam lands under the
vehicle, never ahead: the old rule (never descend into unknown cells) held the altitude of the take-off
ground -- 15 m too high at the bottom (rms 9.47 m over the fall, measured) -- the look-ahead decision now
takes the ground seen under the vehicle as the ground ahead.
"""

from __future__ import annotations

import numpy as np
import pytest

from tools.fly import Scenario, fly

CLEARANCE = 10.0
MIN_CLEARANCE = 2.5  # [safety] min_clearance_m from the clearance (a quarter)
DESCENT = 1.5  # m/s, the emulated ArduPilot's PILOT_SPEED_DN 150


@pytest.fixture(scope="module")
def falling(tmp_path_factory):
    path = tmp_path_factory.mktemp("terrain") / "fall.csv"
    path.write_text("distance_m,elevation_m\n0,0\n30,0\n90,-15\n200,-15\n")
    return path


@pytest.mark.parametrize(
    "planner,mode,controller",
    [("qp", "position", "position"), ("qp", "attitude", "mpc"), ("envelope", "attitude", "mpc")],
)
def test_a_downward_beam_follows_falling_ground(falling, tmp_path, planner, mode, controller):
    scn = Scenario(
        terrain=f"file:{falling}", tilt_deg=0.0, speed_mps=5.0, clearance_m=CLEARANCE, distance_m=100.0,
        planner=planner, mode=mode, controller=controller, start="airborne", log_messages=False,
    )  # fmt: skip
    res = fly(scn, out_dir=tmp_path, companion_topics=("/events",))
    assert res.status.startswith("done"), res.status
    rows = res.truth_rows
    x = np.array([r["x"] for r in rows])
    c = np.array([r["clearance"] for r in rows])
    vz = np.array([r["vz_up"] for r in rows])
    assert not any(r["crashed"] for r in rows) and c.min() > MIN_CLEARANCE  # no ground contact, the floor
    fall = (x >= 40.0) & (x <= 90.0)  # the falling ground, from 10 m after it starts
    e = c[fall] - CLEARANCE
    rms, worst = float(np.sqrt(np.mean(e**2))), float(np.abs(e).max())
    # measured (rms / max): qp position 1.18 / 1.29 m, qp + mpc 1.33 / 1.39 m, envelope + mpc 1.18 / 1.27 m
    # (the ground is followed as it is seen, under the vehicle: a lag); the old code 9.47 / 15.0 m (qp: it
    # never descended), envelope: never done
    assert rms < 2.0 and worst < 2.5, (rms, worst)
    assert vz.min() > -DESCENT - 0.3  # within the descent limit (the autopilot's own overshoot aside)
    texts = [ev["text"] for ev in res.extra["topics"]["/events"]]
    said = [t for t in texts if t.startswith("no look-ahead: following the ground seen")]
    assert len(said) == 1, texts  # said once, in the log (and STATUSTEXT): the decision held all flight

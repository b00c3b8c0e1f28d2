"""Both output modes hold the track on both autopilot flavors, in the SITL's 6-DOF physics (roll and yaw
exist there): headings 0, 45 and 200 deg with a 3 m/s crosswind, and the attitude mode's cross-track loop
as physics (a step in the cross-track error). Measured from the SITL's truth, not the companion's view.

Before the track frame (issue 18): the attitude target carried the vehicle's yaw and no roll, the emulator
levelled roll and yaw, and PX4 got no x/y position: every flight here flew north and drifted with the
wind (the real ArduCopter: 15.8 m off after 100 m in attitude mode; PX4: 4.7 m in position mode).
"""

from __future__ import annotations

import math

import pytest

from companion.control.base import VehicleParams
from companion.control.track import CrossTrack
from tests.companion._track_flight import fly_track

pytestmark = pytest.mark.loopback

DISTANCE_M = 60.0
WIND_MPS = 3.0  # across the track, from its left
REALISTIC = VehicleParams.load("realistic")
# the realistic quad's drag per mass, 1/s (sitl/presets/realistic.toml: 0.3 N/(m/s), 1.5 kg)
DRAG_PER_MASS = 0.3 / 1.5


@pytest.mark.parametrize("heading", [0.0, 45.0, 200.0])
@pytest.mark.parametrize("flavor", ["ardupilot", "px4"])
@pytest.mark.parametrize("mode", ["attitude", "position"])
def test_the_track_is_held_in_a_crosswind(tmp_path, heading, flavor, mode):
    r = fly_track(tmp_path, heading, flavor=flavor, mode=mode, wind_mps=WIND_MPS, gust_mps=0.5,
                  distance_m=DISTANCE_M)  # fmt: skip
    assert r.status.startswith("holding: flew"), r.status
    assert not r.crashed
    # the distance is counted along the track: flown there, not along north
    assert r.s[-1] == pytest.approx(DISTANCE_M, abs=0.5)
    if mode == "position":
        # the autopilot's own position loop on the track (x/y targets on both flavors); measured 0.02-0.16 m
        # rms, 0.04-0.46 m max (the larger ones at 45 and 200 deg: at engagement, while the vehicle turns)
        assert r.rms < 0.3 and r.max < 0.8, (r.rms, r.max)
    else:
        # the cross-track loop's integrator takes out the crosswind's offset: the PD alone leaves
        # e = (k/m) w T^2 (0.40 m here; measured 0.33-0.44 m mean over the second half before the
        # integrator flew single lines). Measured 0.040-0.046 m rms, 0.09-0.11 m max, |mean| <= 0.005 m late
        offset = DRAG_PER_MASS * WIND_MPS * CrossTrack.for_vehicle(REALISTIC).tau_s ** 2
        late = r.e[len(r.e) // 2 :]
        assert abs(sum(late) / len(late)) < 0.1 * offset, (sum(late) / len(late), offset)
        assert r.rms < 0.1 and r.max < 0.25, (r.rms, r.max)
    # the beam looks along the track: the yaw is the heading once the vehicle has turned onto it
    late_yaw = r.yaw_err_deg[len(r.yaw_err_deg) // 2 :]
    assert max(abs(y) for y in late_yaw) < 3.0


@pytest.mark.parametrize("heading,flavor", [(45.0, "ardupilot"), (200.0, "px4")])
def test_a_step_in_cross_track_decays_with_the_loops_time_constant(tmp_path, heading, flavor):
    # the line moves 2 m to the right 20 m along: e steps to -2 m. The loop (PID, CrossTrackI) has a triple
    # pole at -1/T, T = 4 / (g speed_kp) = 0.82 s for this airframe: from e = e0, e' = 0, e'' = -3 e0 / T^2,
    # e/e0 = (1 + t/T - (t/T)^2) exp(-t/T): past the line from 1.62 T, most (24.9 %) at 3 T. The
    # autopilot's roll loop delays the first T (measured 0.62-0.63 against 0.37), then -0.16, -0.29, -0.18
    # at 2, 3, 5 T (ideal -0.135, -0.249, -0.128); 28.8-29.1 % past the line at most
    tau = CrossTrack.for_vehicle(REALISTIC).tau_s
    assert tau == pytest.approx(4.0 / (9.81 * 0.5))
    r = fly_track(tmp_path, heading, flavor=flavor, step_m=2.0, step_at_s=20.0, distance_m=50.0)
    assert r.status.startswith("holding: flew"), r.status
    e0 = r.step[0][1]
    assert e0 == pytest.approx(-2.0, abs=0.05)

    def ratio(t: float) -> float:
        return min(r.step, key=lambda p: abs(p[0] - t))[1] / e0

    assert (1 + 1 - 1) * math.exp(-1) < ratio(tau) < 0.7  # delayed by the autopilot's roll loop, not faster
    for k, tol in ((2, 0.04), (3, 0.06), (5, 0.07)):
        ideal = (1 + k - k * k) * math.exp(-k)
        assert ratio(k * tau) == pytest.approx(ideal, abs=tol), k
    past = max(e / -e0 for _, e in r.step)  # the overshoot: 5 exp(-3) = 24.9 % for the ideal loop
    assert 5 * math.exp(-3) - 0.05 < past < 5 * math.exp(-3) + 0.07, past


@pytest.mark.parametrize("heading,flavor", [(45.0, "ardupilot"), (0.0, "px4")])
def test_position_mode_flies_onto_a_moved_line(tmp_path, heading, flavor):
    # position targets put the carrot on the line itself: the autopilot's own position loop moves the
    # vehicle 2 m across onto a moved line (measured: -1.2 m after 1 s, 0.24 m past it after 3 s, -0.03 m
    # after 6 s). With PX4's former z + vx + vy + vz (0x0DC3) neither flavor moved at all (-2.0 m).
    r = fly_track(tmp_path, heading, flavor=flavor, mode="position", step_m=2.0, step_at_s=20.0,
                  distance_m=50.0)  # fmt: skip
    assert r.status.startswith("holding: flew"), r.status
    after = [e for t, e in r.step if t >= 3.0]
    assert r.step[0][1] == pytest.approx(-2.0, abs=0.05)
    assert max(abs(e) for e in after) < 0.3 and abs(r.step[-1][1]) < 0.1
    assert max(e for _, e in r.step) < 0.35  # overshoot past the new line, of the 2 m step

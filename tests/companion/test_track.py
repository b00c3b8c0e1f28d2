"""The track frame (along s, cross e from LOCAL_NED x, y), its use at the ingest/encode boundary, the beam
geometry in it, and the cross-track loop's gains and bounds."""

import math
import os
import random

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from companion.control.base import VehicleParams  # noqa: E402
from companion.control.track import MIN_TAU_S, CrossTrack  # noqa: E402
from companion.ingest import Ingest, IngestConfig  # noqa: E402
from companion.link import encode  # noqa: E402
from companion.terrain.geometry import beam_hit  # noqa: E402
from companion.track import TrackFrame, wrap_pi  # noqa: E402

_AP = mav.MAVLink(None, srcSystem=1, srcComponent=1)


def wire(msg):
    return _AP.decode(bytearray(msg.pack(_AP)))


@pytest.mark.parametrize(
    "heading,north,east,along,cross",
    [
        (0.0, 3.0, 4.0, 3.0, 4.0),  # north: along = x, cross = y
        (90.0, 0.0, 10.0, 10.0, 0.0),  # east: 10 m east is 10 m along
        (90.0, 10.0, 0.0, 0.0, -10.0),  # ... and 10 m north is 10 m left of it
        (45.0, 1.0, 1.0, math.sqrt(2), 0.0),  # on the north-east diagonal
        (45.0, 1.0, -1.0, 0.0, -math.sqrt(2)),  # left of it
        (180.0, -5.0, 2.0, 5.0, -2.0),  # south: east is left
        (200.0, -math.cos(math.radians(20)), -math.sin(math.radians(20)), 1.0, 0.0),  # 20 deg west of south
    ],
)
def test_track_frame_geometry(heading, north, east, along, cross):
    tf = TrackFrame.from_deg(heading)
    assert tf.to_track(north, east) == pytest.approx((along, cross), abs=1e-12)
    assert tf.to_ned(along, cross) == pytest.approx((north, east), abs=1e-12)


def test_track_frame_round_trip_keeps_distances_and_heading_0_is_exact():
    rnd = random.Random(4)
    for _ in range(200):
        h, x, y = rnd.uniform(-360, 360), rnd.uniform(-1e4, 1e4), rnd.uniform(-1e4, 1e4)
        tf = TrackFrame.from_deg(h)
        s, e = tf.to_track(x, y)
        assert math.hypot(s, e) == pytest.approx(math.hypot(x, y), rel=1e-12)
        assert tf.to_ned(s, e) == pytest.approx((x, y), abs=1e-9)
        # heading 0 is the old frame bit for bit (the thesis flights stay identical)
        assert TrackFrame(0.0).to_track(x, y) == (x, y) and TrackFrame(0.0).to_ned(x, y) == (x, y)
    assert wrap_pi(3.0) == 3.0 and wrap_pi(4.0) == pytest.approx(4.0 - 2 * math.pi)
    tf = TrackFrame.from_deg(200.0)
    assert tf.yaw_to_track(math.radians(-160.0)) == pytest.approx(0.0, abs=1e-12)  # -160 = 200 deg
    assert tf.yaw_to_ned(0.0) == pytest.approx(math.radians(-160.0))
    with pytest.raises(ValueError, match="finite"):
        TrackFrame(float("nan"))


def test_ingest_decodes_into_the_track_frame():
    ing = Ingest(IngestConfig(heading_deg=90.0))
    p = ing.decode(wire(mav.MAVLink_local_position_ned_message(1000, 2.0, 30.0, -10.0, 0.5, 5.0, -1.0)))
    assert (p.x, p.y, p.z) == pytest.approx((30.0, -2.0, -10.0))  # 30 m along the east track, 2 m left
    assert (p.vx, p.vy, p.vz) == pytest.approx((5.0, -0.5, -1.0))
    a = ing.decode(wire(mav.MAVLink_attitude_message(1000, 0.1, -0.2, math.radians(100.0), 0, 0, 0)))
    assert (a.roll, a.pitch, a.yaw) == pytest.approx((0.1, -0.2, math.radians(10.0)), abs=1e-6)
    # heading 0: the message's numbers, unchanged
    p0 = Ingest().decode(wire(mav.MAVLink_local_position_ned_message(1000, 2.0, 30.0, -10.0, 0.5, 5.0, -1.0)))
    assert (p0.x, p0.y, p0.vx, p0.vy) == (2.0, 30.0, 0.5, 5.0)


def test_the_beam_hit_is_along_the_track_when_the_vehicle_faces_it():
    # heading 45, the vehicle on the track yawed onto it: a 45 deg beam at 40 m height hits 40 m ahead along s
    ing = Ingest(IngestConfig(heading_deg=45.0))
    x, y = TrackFrame.from_deg(45.0).to_ned(10.0, 0.0)
    p = ing.decode(wire(mav.MAVLink_local_position_ned_message(1000, x, y, -40.0, 0, 0, 0)))
    a = ing.decode(wire(mav.MAVLink_attitude_message(1000, 0.0, 0.0, math.radians(45.0), 0, 0, 0)))
    s, h = beam_hit(p, a, 40.0 * math.sqrt(2), (math.sqrt(0.5), 0.0, math.sqrt(0.5)))
    assert (s, h) == pytest.approx((50.0, 0.0), abs=1e-4)


def test_targets_go_out_in_local_ned_and_come_back_in_the_track_frame():
    tf = TrackFrame.from_deg(200.0)
    msg = encode.position_target(1.0, 1, 1, 40.0, 0.0, 5.0, 70.0, -3.0, tf)
    ing = Ingest(IngestConfig(heading_deg=200.0))
    lpn = mav.MAVLink_local_position_ned_message(1000, msg.x, msg.y, msg.z, msg.vx, msg.vy, 0.0)
    back = ing.decode(wire(lpn))
    assert (back.x, back.y, back.vx, back.vy) == pytest.approx((70.0, -3.0, 5.0, 0.0), abs=1e-4)


def test_cross_track_gains_from_the_airframe_and_bounds():
    real = VehicleParams.load("realistic")
    ct = CrossTrack.for_vehicle(real)
    assert ct.tau_s == pytest.approx(4.0 / (9.81 * 0.5))  # a quarter of the speed loop's crossover
    assert ct.kp == pytest.approx(1 / ct.tau_s**2) and ct.kd == pytest.approx(2 / ct.tau_s)  # double pole
    assert ct.max_roll == pytest.approx(math.atan(4.0 / 9.81))  # the comfort acceleration, 22 deg
    # right of the track: roll left (negative); the rate damps; both bounded; exactly 0 on the line
    assert ct.roll(1.0, 0.0) == pytest.approx(-math.atan(ct.kp / 9.81))
    assert ct.roll(0.0, 1.0) == pytest.approx(-math.atan(ct.kd / 9.81))
    assert ct.roll(-100.0, 0.0) == ct.max_roll and ct.roll(100.0, 0.0) == -ct.max_roll
    assert ct.roll(0.0, 0.0) == 0.0
    # the thesis airframe's B.5 speed gain (9 rad per m/s) would be a 45 ms loop: floored
    assert CrossTrack.for_vehicle(VehicleParams.load("thesis")).tau_s == MIN_TAU_S
    with pytest.raises(ValueError, match="tau_s > 0"):
        CrossTrack(0.0, 0.3, 9.81)

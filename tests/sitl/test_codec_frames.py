"""The hand-built telemetry frames (``sitl.autopilot.codec.Frame``) are byte-for-byte pymavlink's encoder."""

from __future__ import annotations

import math
import os
import random

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.autopilot import streams as S
from sitl.dynamics.truth import VehicleTruth
from sitl.rangefinder import Reading
from sitl.sim import SimConfig, Simulator

EARTH_RADIUS_M = 6378137.0
LAT, LON = 47.397742, 8.545594


def _truth(rng: random.Random) -> VehicleTruth:
    u = rng.uniform
    return VehicleTruth(
        x=u(-3e3, 3e3), y=u(-50, 50), alt=u(-10, 500), vx=u(-30, 30), vy=u(-5, 5), vz_up=u(-20, 20),
        roll=u(-1, 1), pitch=u(-1, 1), yaw=u(-3.1, 3.1), roll_rate=u(-3, 3), pitch_rate=u(-3, 3),
        yaw_rate=u(-3, 3), thrust_n=u(0, 100),
    )  # fmt: skip


def _reference(codec, mid: int, t: float, tr, reading) -> bytes:
    """What pymavlink's own encoders produce for the same values (the codec's former implementation)."""
    mav, ap = codec.mav, codec.ap
    ms = int(t * 1000.0)
    if mid == S.ATTITUDE:
        m = mav.attitude_encode(ms, tr.roll, tr.pitch, tr.yaw, tr.roll_rate, tr.pitch_rate, tr.yaw_rate)
    elif mid == S.LOCAL_POSITION_NED:
        m = mav.local_position_ned_encode(ms, tr.x, tr.y, -tr.alt, tr.vx, tr.vy, -tr.vz_up)
    elif mid == S.HEARTBEAT:
        m = mav.heartbeat_encode(2, ap.flavor.autopilot, ap.base_mode, ap.mode.custom_mode, ap.system_status)
    elif mid == S.GLOBAL_POSITION_INT:
        lat = LAT + math.degrees(tr.x / EARTH_RADIUS_M)
        lon = LON + math.degrees(tr.y / (EARTH_RADIUS_M * math.cos(math.radians(LAT))))
        cm = lambda v: max(-32768, min(32767, int(round(v * 100))))  # noqa: E731
        m = mav.global_position_int_encode(
            ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(tr.alt * 1000)),
            int(round((tr.alt - ap.home_alt) * 1000)), cm(tr.vx), cm(tr.vy), cm(-tr.vz_up),
            int(round(math.degrees(tr.yaw) * 100)) % 36000,
        )  # fmt: skip
    elif mid == S.ALTITUDE:
        nan = math.nan
        m = mav.altitude_encode(int(t * 1e6), tr.alt, tr.alt, tr.alt, tr.alt - ap.home_alt, nan, nan)
    elif mid == S.SYS_STATUS:
        from sitl.autopilot.codec import NEEDS_EKF, SENSORS

        health = SENSORS if ap.ekf_ready else SENSORS & ~NEEDS_EKF
        if reading is None or (t - reading.t) > 0.5:
            health &= ~mavlink.MAV_SYS_STATUS_SENSOR_LASER_POSITION
        ctl_present, ctl_on = ap.rules.control_sensors()
        health |= mavlink.MAV_SYS_STATUS_GEOFENCE | ctl_on  # no fence enabled: healthy, not present
        m = mav.sys_status_encode(
            SENSORS | ctl_present, SENSORS | ctl_on, health, 200, 12600, -1, 100, 0, 0, 0, 0, 0, 0
        )
    elif mid == S.EXTENDED_SYS_STATE:
        m = mav.extended_sys_state_encode(0, ap.landed_state)
    elif mid == S.DISTANCE_SENSOR:
        if reading.distance_m is None:
            cur, q = codec.max_cm + 1, 1
        else:
            cur, q = max(0, min(65535, int(round(reading.distance_m * 100)))), 100
        m = mav.distance_sensor_encode(
            int(reading.t * 1000.0), codec.min_cm, codec.max_cm, cur, 0, 0, codec.orientation,
            codec.covariance, 0.0, 0.0, codec.quat, q,
        )  # fmt: skip
    else:
        raise AssertionError(mid)
    return m.pack(mav)


STREAMED = (
    S.ATTITUDE, S.LOCAL_POSITION_NED, S.HEARTBEAT, S.GLOBAL_POSITION_INT, S.ALTITUDE, S.SYS_STATUS,
    S.EXTENDED_SYS_STATE, S.DISTANCE_SENSOR,
)  # fmt: skip


def test_frames_are_pymavlinks_bytes_for_random_states_both_flavors_and_seq_wrap():
    rng = random.Random(7)
    for flavor, orientation in (("ardupilot", "custom"), ("px4", "pitch270")):
        sim = Simulator(SimConfig(flavor=flavor, terrain="flat", orientation=orientation), [])
        codec = sim.codec
        sim.autopilot.home_alt = 12.5
        codec.mav.seq = 250  # crosses the 255 -> 0 wrap below
        for k in range(300):
            tr = _truth(rng)
            t = rng.uniform(0, 4000)
            d = None if k % 5 == 0 else rng.uniform(0, 700)
            reading = Reading(t=t - rng.uniform(0, 1), distance_m=d, true_m=d, dropout=False, spike=False)
            sim.autopilot.armed = k % 2 == 0
            for mid in STREAMED:
                seq = codec.mav.seq
                got = codec.encode(mid, t, tr, reading)
                assert codec.mav.seq == (seq + 1) & 0xFF  # one counter, one step per message
                codec.mav.seq = seq
                want = _reference(codec, mid, t, tr, reading)
                codec.mav.seq = (seq + 1) & 0xFF
                assert got == want, (flavor, mid, k)


def test_frames_parse_back_with_increasing_seq():
    sim = Simulator(SimConfig(terrain="flat"), [])
    tr = _truth(random.Random(1))
    parser = mavlink.MAVLink(None)
    seqs = []
    for mid in (S.LOCAL_POSITION_NED, S.ATTITUDE, S.HEARTBEAT):
        (m,) = parser.parse_buffer(sim.codec.encode(mid, 1.234, tr, None))
        seqs.append(m.get_seq())
        assert (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)
    assert seqs == [0, 1, 2]
    assert m.get_type() == "HEARTBEAT" and m.autopilot == 3 and m.mavlink_version == 3


def test_all_zero_payload_keeps_one_byte_like_pymavlink():
    from sitl.autopilot.codec import Frame

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.seq = 9
    want = mav.extended_sys_state_encode(0, 0).pack(mav)
    assert Frame(mavlink.MAVLink_extended_sys_state_message, 1, 1).pack(9, 0, 0) == want
    assert len(want) == 10 + 1 + 2

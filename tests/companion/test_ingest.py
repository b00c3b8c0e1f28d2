"""Ingest: MAVLink units -> SI at the boundary, rejections counted by reason, no return, reboot."""

import math
import os

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from companion.ingest import Ingest, IngestConfig, beam_from_quaternion, tilt_quaternion  # noqa: E402
from companion.messages import Attitude, Position, RangeSample  # noqa: E402

_AP = mav.MAVLink(None, srcSystem=1, srcComponent=1)
_GCS = mav.MAVLink(None, srcSystem=255, srcComponent=190)


def wire(msg, link=_AP):
    """Encode and parse, exactly as over a real link (message keeps its source system)."""
    return link.decode(bytearray(msg.pack(link)))


def dist(ms=1000, cm=5657, lo=20, hi=7000, orient=100, q=None, sq=100, cov=255, sid=0):
    q = tilt_quaternion(math.radians(45)) if q is None else q
    return mav.MAVLink_distance_sensor_message(ms, lo, hi, cm, 0, sid, orient, cov, 0.0, 0.0, q, sq)


def test_distance_sensor_units_and_tilt_45_quaternion():
    ing = Ingest()
    r = ing.decode(wire(dist(ms=1234, cm=5657, lo=20, hi=7000, cov=25)))
    assert isinstance(r, RangeSample)
    assert r.t == pytest.approx(1.234)
    assert r.distance_m == pytest.approx(56.57)
    assert (r.min_m, r.max_m) == (pytest.approx(0.2), pytest.approx(70.0))
    assert r.beam_body == pytest.approx((0.70710678, 0.0, 0.70710678), abs=1e-6)
    assert r.variance == pytest.approx(25e-4)  # cm^2 -> m^2
    assert ing.accepted["DISTANCE_SENSOR"] == 1 and ing.t_latest == pytest.approx(1.234)


@pytest.mark.parametrize("tilt_deg", [0.0, 20.0, 45.0, 60.0])
def test_quaternion_beam_is_sin_0_cos(tilt_deg):
    a = math.radians(tilt_deg)
    assert beam_from_quaternion(tilt_quaternion(a)) == pytest.approx(
        (math.sin(a), 0.0, math.cos(a)), abs=1e-12
    )


@pytest.mark.parametrize(
    ("orient", "beam"), [(25, (0, 0, 1)), (0, (1, 0, 0)), (24, (0, 0, -1)), (2, (0, 1, 0))]
)
def test_enum_orientations(orient, beam):
    r = Ingest().decode(wire(dist(orient=orient, q=(0, 0, 0, 0))))
    assert r.beam_body == pytest.approx(beam)


def test_tilt_override_replaces_pitch270():
    r = Ingest(IngestConfig(tilt_deg=30.0, tilt_override=True)).decode(wire(dist(orient=25, q=(0, 0, 0, 0))))
    assert r.beam_body == pytest.approx((0.5, 0.0, math.sqrt(3) / 2))


def test_attitude_and_position():
    ing = Ingest()
    a = ing.decode(wire(mav.MAVLink_attitude_message(2000, 0.1, -0.2, 0.3, 0.01, 0.02, 0.03)))
    p = ing.decode(wire(mav.MAVLink_local_position_ned_message(2010, 5.0, 1.0, -40.0, 10.0, 0.0, -1.0)))
    assert isinstance(a, Attitude) and a.t == pytest.approx(2.0)
    assert (a.roll, a.pitch, a.yaw) == pytest.approx((0.1, -0.2, 0.3))
    assert isinstance(p, Position) and p.alt == pytest.approx(40.0) and p.vz_up == pytest.approx(1.0)
    assert ing.accepted["ATTITUDE"] == 1 and ing.accepted["LOCAL_POSITION_NED"] == 1


def test_each_rejection_reason_is_counted():
    ing = Ingest(IngestConfig(sensor_id=0))
    assert ing.decode(wire(dist(ms=10_000))) is not None
    nan = dist(ms=10_000)
    nan._header.srcSystem = 1  # unpacked: uint16 cannot carry NaN on the wire, a replay object can
    nan.current_distance = float("nan")
    cases = [
        (nan, "range_nan"),
        (wire(dist(ms=10_000, cm=10)), "range_below_min"),
        (wire(dist(ms=10_000), _GCS), "wrong_sysid"),
        (wire(dist(ms=9_400)), "stale"),
        (wire(dist(ms=10_000, q=(0, 0, 0, 0))), "bad_quaternion"),
        (wire(dist(ms=10_000, q=(0.5, 0, 0.5, 0))), "bad_quaternion"),
        (wire(dist(ms=10_000, cm=3000, sq=1)), "signal_invalid"),
        (wire(dist(ms=10_000, sid=3)), "wrong_sensor_id"),
        (wire(dist(ms=10_000, orient=40)), "unsupported_orientation"),
    ]
    for msg, reason in cases:
        before = ing.rejected[reason]
        assert ing.decode(msg) is None, reason
        assert ing.rejected[reason] == before + 1, reason
    assert sum(ing.rejected.values()) == len(cases)
    assert ing.accepted["DISTANCE_SENSOR"] == 1


def test_slightly_out_of_order_is_not_stale():
    ing = Ingest()
    ing.decode(wire(mav.MAVLink_attitude_message(5000, 0, 0, 0, 0, 0, 0)))
    assert ing.decode(wire(dist(ms=4600))) is not None  # 0.4 s older < stale_s 0.5
    assert ing.t_latest == pytest.approx(5.0)


@pytest.mark.parametrize(("cm", "sq"), [(7001, 0), (7001, 1), (7000, 1)])
def test_no_return_is_a_sample_without_distance(cm, sq):
    ing = Ingest()
    r = ing.decode(wire(dist(cm=cm, sq=sq)))
    assert isinstance(r, RangeSample) and r.distance_m is None and r.max_m == pytest.approx(70.0)
    assert ing.accepted["no_return"] == 1 and not ing.rejected


def test_reboot_detected_and_state_reset():
    ing = Ingest()
    ing.decode(wire(mav.MAVLink_attitude_message(100_000, 0, 0, 0, 0, 0, 0)))
    ing.decode(wire(mav.MAVLink_local_position_ned_message(100_000, 0, 0, -40, 10, 0, 0)))
    assert ing.position is not None and not ing.pop_reboot()
    r = ing.decode(wire(dist(ms=1500)))  # clock restarted
    assert r is not None and r.t == pytest.approx(1.5)
    assert ing.reboots == 1 and ing.t_latest == pytest.approx(1.5)
    assert ing.position is None and ing.attitude is None
    assert ing.pop_reboot() and not ing.pop_reboot()
    assert ing.rejected["stale"] == 0


def test_unused_message_types_are_ignored_not_rejected():
    ing = Ingest()
    assert ing.decode(wire(mav.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3))) is None
    assert ing.ignored["HEARTBEAT"] == 1 and not ing.rejected

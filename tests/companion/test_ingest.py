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


_S = math.sqrt(0.5)


@pytest.mark.parametrize(
    ("orient", "beam"),
    [
        (25, (0, 0, 1)),  # PITCH_270: down
        (39, (_S, 0, _S)),  # PITCH_315: the 45 deg forward-down mount
        (40, (_S, 0, _S)),  # ROLL_90_PITCH_315: rolled about its own beam, same beam
        (0, (1, 0, 0)),  # NONE: forward
        (24, (0, 0, -1)),  # PITCH_90: up
        (2, (0, 1, 0)),  # YAW_90: right (FRD)
        (6, (0, -1, 0)),  # YAW_270: left
        (12, (-1, 0, 0)),  # PITCH_180: back
        (26, (0, -1, 0)),  # PITCH_180_YAW_90: (-1, 0, 0) turned 90 deg right -> left
        (33, (0, 0, 1)),  # ROLL_90_PITCH_270: down
    ],
)
def test_enum_orientations(orient, beam):
    r = Ingest().decode(wire(dist(orient=orient, q=(0, 0, 0, 0))))
    assert r.beam_body == pytest.approx(beam, abs=1e-12)


def _angles_from_name(name: str) -> tuple[float, float, float]:
    """MAV_SENSOR_ROTATION_ROLL_90_PITCH_68_YAW_293 -> (90, 68, 293): the rotation the name defines."""
    parts = name.removeprefix("MAV_SENSOR_ROTATION_").split("_")
    angles = {"ROLL": 0.0, "PITCH": 0.0, "YAW": 0.0}
    for axis, deg in zip(parts[::2], parts[1::2], strict=True):
        angles[axis] = float(deg)
    return angles["ROLL"], angles["PITCH"], angles["YAW"]


@pytest.mark.parametrize("orient", range(41))
def test_every_enum_orientation_is_its_defined_rotation(orient):
    # pymavlink's MAV_SENSOR_ORIENTATION names the Euler angles; scipy rotates body +x by them
    # (intrinsic Z-Y-X: yaw, then pitch, then roll, as ArduPilot's and PX4's rotation tables do).
    from scipy.spatial.transform import Rotation

    from companion.ingest.decode import SENSOR_ROTATIONS

    entry = mav.enums["MAV_SENSOR_ORIENTATION"][orient]
    roll, pitch, yaw = (0.0, 0.0, 0.0) if entry.name.endswith("_NONE") else _angles_from_name(entry.name)
    value, name, *table = SENSOR_ROTATIONS[orient]
    assert (value, "MAV_SENSOR_ROTATION_" + name, tuple(table)) == (orient, entry.name, (roll, pitch, yaw))
    expected = Rotation.from_euler("ZYX", [yaw, pitch, roll], degrees=True).apply([1.0, 0.0, 0.0])
    r = Ingest().decode(wire(dist(orient=orient, q=(0, 0, 0, 0))))
    assert r is not None and r.beam_body == pytest.approx(tuple(expected), abs=1e-9)
    assert math.isclose(sum(c * c for c in r.beam_body), 1.0)


def test_orientation_custom_uses_the_quaternion_not_the_table():
    q = tilt_quaternion(math.radians(30))
    r = Ingest().decode(wire(dist(orient=100, q=q)))
    assert r.beam_body == pytest.approx((0.5, 0.0, math.sqrt(3) / 2))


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
        (wire(dist(ms=10_000, orient=41)), "unsupported_orientation"),  # 41-99: not defined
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
    assert ing.decode(wire(dist(ms=1500))) is None  # clock restarted: a range sample alone is stale...
    assert ing.reboots == 0 and ing.rejected["stale"] == 1
    ing.decode(wire(mav.MAVLink_attitude_message(1_505, 0, 0, 0, 0, 0, 0)))  # ...the vehicle state says so
    assert ing.reboots == 1 and ing.t_latest == pytest.approx(1.505)
    assert ing.position is None and ing.attitude is not None and ing.attitude.t == pytest.approx(1.505)
    assert ing.pop_reboot() and not ing.pop_reboot()
    r = ing.decode(wire(dist(ms=1510)))
    assert r is not None and r.t == pytest.approx(1.51)


def test_unused_message_types_are_ignored_not_rejected():
    ing = Ingest()
    assert ing.decode(wire(mav.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3))) is None
    assert ing.ignored["HEARTBEAT"] == 1 and not ing.rejected


@pytest.mark.parametrize(
    "fields",
    [(1e38, 0.0, -40.0, 10.0, 0.0, 0.0), (0.0, 0.0, -2.0e6, 0.0, 0.0, 0.0), (0.0, 0.0, -40.0, 0.0, 0.0, 3e3)],
)
def test_an_absurd_position_is_rejected_not_flown(fields):
    """float32 carries 1e38 m; a hostile or corrupt frame must not reach the map (it raised there)."""
    ing = Ingest()
    assert ing.decode(wire(mav.MAVLink_local_position_ned_message(2010, *fields))) is None
    assert ing.rejected["position_absurd"] == 1 and ing.position is None
    ok = ing.decode(wire(mav.MAVLink_local_position_ned_message(2020, 5.0e5, 0.0, -40.0, 99.0, 0.0, 0.0)))
    assert isinstance(ok, Position) and ok.x == pytest.approx(5.0e5)  # 500 km from the origin is real


def test_an_old_rangefinder_sample_is_stale_not_a_reboot():
    """A silent sensor whose last reading is re-sent with its old time (seen in a dropout) must not reset
    the pipeline as a reboot would; a vehicle-state message that far back still is one."""
    ing = Ingest()
    assert ing.decode(wire(mav.MAVLink_local_position_ned_message(10_000, 0.0, 0.0, -40.0, 10.0, 0, 0)))
    assert ing.decode(wire(dist(ms=7_992))) is None
    assert ing.rejected["stale"] == 1 and ing.reboots == 0 and not ing.pop_reboot()
    assert ing.decode(wire(mav.MAVLink_attitude_message(5_000, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)))
    assert ing.reboots == 1 and ing.pop_reboot()


@pytest.mark.parametrize(
    ("orient", "q_deg", "tilt_deg", "said"),
    [
        # PX4 SIH / ArduPilot's default RNGFND1_ORIENT 25: down, against a 45 deg mount
        (
            25,
            None,
            45.0,
            "orientation 25: its beam is tilted 0.0 deg from down toward the nose (0.0 deg sideways)",
        ),
        (39, None, 45.0, None),  # PITCH_315: 45 deg forward-down, as configured
        (39, None, 40.0, "orientation 39: its beam is tilted 45.0 deg"),  # 5 deg off: more than 3
        (39, None, 43.0, None),  # 2 deg off: within TILT_TOLERANCE_DEG
        (
            2,
            None,
            0.0,
            "orientation 2: its beam is tilted 0.0 deg from down toward the nose (90.0 deg sideways)",
        ),
        (100, 30.0, 45.0, "orientation 100 (quaternion): its beam is tilted 30.0 deg"),
        (100, 45.0, 45.0, None),
    ],
)
def test_a_reported_orientation_that_contradicts_tilt_deg_is_named_and_decoded_as_reported(
    orient, q_deg, tilt_deg, said
):
    q = (0, 0, 0, 0) if q_deg is None else tilt_quaternion(math.radians(q_deg))
    ing = Ingest(IngestConfig(tilt_deg=tilt_deg))
    r = ing.decode(wire(dist(orient=orient, q=q)))
    assert r is not None  # decoded as reported: what run does about it is [ingest] orientation_mismatch's
    if said is None:
        assert ing.orientation_mismatch is None
    else:
        assert said in ing.orientation_mismatch, ing.orientation_mismatch
        assert ing.orientation_mismatch.endswith(f"but [mission] tilt_deg = {tilt_deg:g} (--tilt-deg)")


def test_tilt_override_never_contradicts_and_the_setting_is_checked():
    ing = Ingest(IngestConfig(tilt_deg=45.0, tilt_override=True))
    assert ing.decode(wire(dist(orient=25, q=(0, 0, 0, 0)))) is not None and ing.orientation_mismatch is None
    with pytest.raises(ValueError, match="orientation_mismatch must be one of"):
        Ingest(IngestConfig(orientation_mismatch="ignore"))

"""The attitude thrust as each autopilot reads it, and the hover learnt in flight.

ArduCopter raises an attitude target's throttle by 1/cos(tilt) (ATC_ANGLE_BOOST 1): the companion sends the
vertical thrust there and the body thrust to PX4; the emulator's ArduPilot flavor boosts as ArduCopter does.
The hover throttle parameter is a stored number: with it 10 % off the true hover the vehicle neither climbs
nor sinks, since the hover is learnt in flight."""

import math

import pytest

from companion.link import encode
from sitl.autopilot.ardupilot import ARDUPILOT
from sitl.dynamics.truth import planar_truth
from tools.fly import Scenario, fly


def at_pitch(pitch: float):
    return planar_truth(0.0, 10.0, 0.0, 0.0, pitch, 0.0, 10.0)


def test_the_throttle_is_the_vertical_thrust_where_the_autopilot_boosts_it():
    # 12 N of body thrust at 0.3 rad on a 30 N vehicle
    assert encode.throttle(12.0, 30.0, 0.3, vertical=False) == pytest.approx(0.4, rel=1e-12)
    assert encode.throttle(12.0, 30.0, 0.3, vertical=True) == pytest.approx(0.4 * math.cos(0.3), rel=1e-12)
    assert encode.throttle(40.0, 30.0, 0.0, vertical=False) == 1.0  # clamped
    assert encode.throttle(40.0, 30.0, 0.0, vertical=False, clamp=False) == pytest.approx(4 / 3)
    msg = encode.attitude_target(1.0, 1, 1, -0.3, 12.0, 30.0, vertical=True)
    assert msg.thrust == pytest.approx(0.4 * math.cos(0.3), rel=1e-6)  # float32 on the wire
    with pytest.raises(ValueError, match="thrust_max_n"):
        encode.throttle(1.0, 0.0, 0.0, vertical=False)


def test_the_ardupilot_flavor_boosts_the_throttle_as_arducopter_does():
    """AC_AttitudeControl_Multi::get_throttle_boosted: 1/cos(tilt), faded out between 60 and 90 deg."""

    class AP:
        params = {"ATC_ANGLE_BOOST": 1}

    rules = ARDUPILOT.rules(AP())
    assert rules.thrust_boost(at_pitch(0.0)) == 1.0
    assert rules.thrust_boost(at_pitch(-0.5)) == pytest.approx(1 / math.cos(0.5), rel=1e-12)
    c85 = math.cos(math.radians(85))  # 10 cos(tilt) = 0.87: faded; 1 / max(cos, 0.1) = 10
    assert rules.thrust_boost(at_pitch(math.radians(85))) == pytest.approx(10 * c85 * 10, rel=1e-12)
    AP.params = {"ATC_ANGLE_BOOST": 0}
    assert rules.thrust_boost(at_pitch(-0.5)) == 1.0


@pytest.mark.loopback
@pytest.mark.parametrize("flavor", ["ardupilot", "px4"])
@pytest.mark.parametrize("error", [0.1, -0.1])
def test_a_hover_parameter_10_percent_off_neither_climbs_nor_sinks(tmp_path, flavor, error):
    """The realistic quad (6-DOF) at 10 m over flat ground, 5 m/s, the autopilot reporting a hover throttle
    10 % off the true one (as a stored MOT_THST_HOVER is): the learnt hover holds the height within
    0.15 m rms and 0.5 m at most. Without learning (the parameter believed) +10 % climbed to 17.5 m, rms
    5.8 m (ArduPilot)."""
    scn = Scenario(
        preset="realistic", physics="full", flavor=flavor, terrain="flat", clearance_m=10.0, speed_mps=5.0,
        distance_m=100.0, start="hover", hover_param_error=error, log_messages=False,
    )  # fmt: skip
    res = fly(scn, out_dir=tmp_path, until="holding", companion_topics=("/calibration", "/command"))
    m = res.metrics
    assert res.failure is None and m["completed"], res.failure
    assert m["rms_err"] < 0.15 and m["max_err"] < 0.5, (m["rms_err"], m["max_err"])
    true_hover = 0.5  # realistic: m g / thrust_max = 1.5 x 9.81 / 29.43
    learnt = [c for c in res.extra["topics"]["/calibration"] if c["kind"] == "measured"]
    assert learnt and learnt[-1]["measured_hover"] == pytest.approx(true_hover, rel=0.03)
    # the controller continues its flight under the learnt model: no step in the pitch where it came in
    # (rebuilt from rest, the speed loop's integral was dropped: a 0.098 rad step in one cycle here, and
    # -0.39 -> +0.02 rad on real PX4 SIH at 5 m/s), none above the flight's own 99th-percentile cycle step
    cmd = res.extra["topics"]["/command"]
    steps = sorted(abs(b["pitch"] - a["pitch"]) for a, b in zip(cmd, cmd[1:], strict=False))
    p99 = steps[int(0.99 * len(steps))]
    for c in learnt:
        k = next(i for i, row in enumerate(cmd) if row["t"] > c["t"])
        step = abs(cmd[k]["pitch"] - cmd[k - 1]["pitch"])
        assert step <= p99, (c["t"], cmd[k - 1]["pitch"], cmd[k]["pitch"], p99)

"""SYS_STATUS sensor bits as ArduCopter reports them: the geofence is healthy unless breached, and present and
enabled only with FENCE_ENABLE set (MAVProxy announces a clear health bit as "fence breach")."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.autopilot import streams as S
from sitl.dynamics.truth import VehicleTruth
from sitl.sim import SimConfig, Simulator

FENCE = mavlink.MAV_SYS_STATUS_GEOFENCE


def _sys_status(sim: Simulator, t: float):
    tr = VehicleTruth(x=0, y=0, alt=0, vx=0, vy=0, vz_up=0, roll=0, pitch=0, yaw=0, roll_rate=0,
                      pitch_rate=0, yaw_rate=0, thrust_n=0)  # fmt: skip
    (m,) = mavlink.MAVLink(None).parse_buffer(sim.codec.encode(S.SYS_STATUS, t, tr, None))
    return m


def test_no_fence_by_default_and_healthy_before_and_after_the_estimate():
    for flavor in ("ardupilot", "px4"):
        sim = Simulator(SimConfig(flavor=flavor, terrain="flat", ekf_delay_s=5.0), [])
        for ekf in (False, True):
            sim.autopilot.t = 6.0 if ekf else 1.0
            m = _sys_status(sim, 1.0)
            assert m.onboard_control_sensors_present & FENCE == 0, flavor
            assert m.onboard_control_sensors_enabled & FENCE == 0, flavor
            assert m.onboard_control_sensors_health & FENCE == FENCE, (flavor, ekf)
            # the estimator bits still follow the estimate
            assert bool(m.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_AHRS) == ekf


def test_fence_enable_makes_it_present_and_enabled():
    sim = Simulator(SimConfig(terrain="flat"), [])
    assert sim.autopilot.params["FENCE_ENABLE"] == 0  # ArduCopter's default
    sim.autopilot.handle_param_set("FENCE_ENABLE", 1)
    m = _sys_status(sim, 1.0)
    assert m.onboard_control_sensors_present & FENCE == FENCE
    assert m.onboard_control_sensors_enabled & FENCE == FENCE
    assert m.onboard_control_sensors_health & FENCE == FENCE


def test_mavproxy_fence_module_says_nothing_on_our_sys_status():
    """MAVProxy's own fence handler, fed the SITL's SYS_STATUS before and after the position estimate."""
    import pytest

    fence = pytest.importorskip("MAVProxy.modules.mavproxy_fence")
    said = []

    class Module:
        present, enabled, healthy = False, False, True  # the module's start state
        console = type("C", (), {"set_status": lambda *a, **k: None})()

        def say(self, text):
            said.append(text)

    sim = Simulator(SimConfig(terrain="flat", ekf_delay_s=5.0), [])
    mod = Module()
    for ekf in (False, True):
        sim.autopilot.t = 6.0 if ekf else 1.0
        fence.FenceModule.handle_sys_status(mod, _sys_status(sim, 1.0))
    assert said == []


def test_arducopter_control_bits_follow_the_mode():
    rate = mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    att = mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    yaw = mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    z = mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    xy = mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    sim = Simulator(SimConfig(terrain="flat"), [])
    ap = sim.autopilot
    base = rate | att | yaw
    want = {"STABILIZE": base, "ALT_HOLD": base | z, "GUIDED": base | z | xy, "LOITER": base | z | xy,
            "LAND": base | z | xy}  # fmt: skip
    for mode, on in want.items():
        ap.mode = ap.flavor.mode(mode)
        m = _sys_status(sim, 1.0)
        ctl = rate | att | yaw | z | xy
        assert m.onboard_control_sensors_present & ctl == ctl, mode
        assert m.onboard_control_sensors_enabled & ctl == on, mode
        assert m.onboard_control_sensors_health & ctl == on, mode
    px4 = Simulator(SimConfig(flavor="px4", terrain="flat"), [])
    assert _sys_status(px4, 1.0).onboard_control_sensors_present & (z | xy) == 0  # not emulated for PX4

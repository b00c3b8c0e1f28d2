"""ArduPilot-flavor behaviour of the emulated autopilot, over the in-memory MAVLink pipe (real bytes)."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.link.memory import pipe_pair
from sitl.autopilot.control import AltitudeController, VelocityController
from sitl.autopilot.flavors import ARDUPILOT, PX4, interpret_position_target
from sitl.sim import SimConfig, Simulator


class Rig:
    """A simulator and a pymavlink client on the two ends of a pipe; time advances only in ``run``."""

    def __init__(self, **cfg):
        cfg.setdefault("terrain", "flat")
        cfg.setdefault("noise", "none")
        self.a, self.b = pipe_pair()
        self.sim = Simulator(SimConfig(**cfg), [self.a])
        self.c = self.b.mav
        self.seen: list = []

    def run(self, seconds: float, each=None) -> list:
        got = []
        for _ in range(int(round(seconds / 0.01))):
            if each is not None:
                each()
            self.sim.step_period()
            while (m := self.b.recv_msg()) is not None:
                got.append(m)
        self.seen.extend(got)
        return got

    def cmd(self, command, *p, wait=0.02):
        p = list(p) + [0.0] * (7 - len(p))
        self.c.command_long_send(1, 1, command, 0, *p)
        return [m for m in self.run(wait) if m.get_type() == "COMMAND_ACK" and m.command == command]

    def texts(self, got=None) -> list[str]:
        return [m.text for m in (self.seen if got is None else got) if m.get_type() == "STATUSTEXT"]

    def takeoff(self, alt=40.0, mode=4):
        self.run(1.1)  # EKF ready after 1 s
        assert self.cmd(176, 1, mode)[0].result == 0
        assert self.cmd(400, 1)[0].result == 0
        assert self.cmd(22, 0, 0, 0, 0, 0, 0, alt)[0].result == 0
        self.run(alt / 2.5 + 3)

    @property
    def tr(self):
        return self.sim.truth

    def posvel(self, mask, x, alt, vx, vz_up=0.0):
        self.c.set_position_target_local_ned_send(
            int(self.sim.t * 1000), 1, 1, 1, mask, x, 0, -alt, vx, 0, -vz_up, 0, 0, 0, 0, 0
        )


# ---------------------------------------------------------------- pure parts
def test_group_rules_of_ardupilot_vs_per_axis_px4():
    # ArduPilot: 0x0DF3 (z + vx only) has x/y ignored and vy/vz ignored -> nothing valid -> stop.
    assert interpret_position_target(ARDUPILOT, 0x0DF3, 5, 10, 40, 0).kind == "stop"
    t = interpret_position_target(ARDUPILOT, 0x0DC0, 5, 10, 40, 1)
    assert (t.kind, t.x, t.vx, t.alt, t.vz_up) == ("posvel", 5, 10, 40, 1)
    assert interpret_position_target(ARDUPILOT, 0x0DC7, 5, 10, 40, 1).kind == "vel"
    p = interpret_position_target(PX4, 0x0DF3, 5, 10, 40, 1)
    assert (p.x, p.vx, p.alt, p.vz_up) == (None, 10, 40, None)
    p = interpret_position_target(PX4, 0x0DD3, 5, 10, 40, 1)
    assert (p.x, p.vx, p.alt, p.vz_up) == (None, 10, 40, 1)


def test_altitude_pid_is_table_4_1_with_thrust_clamp():
    c = AltitudeController(1.0, 9.8, 0.0, 100.0)
    # first step: U = m (g + Kp e + Ki * e dt / 2 * ... ) with e = 1, no rate
    u = c.update(0.01, 41.0, 0.0, 40.0, 0.0)
    assert u == pytest.approx(9.8 + 13.8 * 1.0 + 8.27 * 0.01, abs=1e-9)
    assert c.update(0.01, 100.0, 0.0, 40.0, 0.0) == 100.0  # clamp
    assert c.update(0.01, 0.0, 0.0, 40.0, 0.0) == 0.0  # never negative


def test_velocity_pid_pitch_sign_and_tilt_clamp():
    v = VelocityController(0.2)
    # need to speed up forward -> nose down (negative pitch) in our convention, clamped to 0.2 rad
    assert v.update(0.0025, 10.0, 0.0) == -0.2
    v.reset()
    assert v.update(0.0025, 0.01, 0.0) == pytest.approx(-0.09)  # 9 * 0.01, no derivative on the first step


# ---------------------------------------------------------------- behaviour over MAVLink
def test_heartbeat_identity_and_boot_mode():
    r = Rig()
    hb = [m for m in r.run(1.05) if m.get_type() == "HEARTBEAT"]
    assert len(hb) == 2  # 1 Hz, t = 0.01 and 1.01
    assert (hb[0].type, hb[0].autopilot, hb[0].custom_mode, hb[0].system_status) == (2, 3, 0, 3)
    assert hb[0].base_mode == 1 | 16 | 64  # CUSTOM_MODE | STABILIZE | MANUAL_INPUT, disarmed


def test_default_stream_rates():
    r = Rig()
    got = r.run(2.0)
    count = {
        n: sum(1 for m in got if m.get_type() == n)
        for n in (
            "ATTITUDE",
            "LOCAL_POSITION_NED",
            "GLOBAL_POSITION_INT",
            "ALTITUDE",
            "SYS_STATUS",
            "EXTENDED_SYS_STATE",
            "DISTANCE_SENSOR",
        )
    }
    assert count == {
        "ATTITUDE": 100,
        "LOCAL_POSITION_NED": 100,
        "GLOBAL_POSITION_INT": 20,
        "ALTITUDE": 20,
        "SYS_STATUS": 4,
        "EXTENDED_SYS_STATE": 4,
        "DISTANCE_SENSOR": 200,
    }
    ts = [m.time_boot_ms for m in got if m.get_type() == "ATTITUDE"]
    assert ts[:3] == [10, 30, 50]  # simulated time in the stamps, 50 Hz


def test_set_message_interval_changes_and_stops_streams():
    r = Rig()
    assert r.cmd(511, 30, 100000)[0].result == 0  # ATTITUDE 10 Hz
    assert r.cmd(511, 132, -1)[0].result == 0  # DISTANCE_SENSOR off
    got = r.run(1.0)
    assert sum(m.get_type() == "ATTITUDE" for m in got) == 10
    assert sum(m.get_type() == "DISTANCE_SENSOR" for m in got) == 0
    r.cmd(511, 30, 0)  # default again
    assert sum(m.get_type() == "ATTITUDE" for m in r.run(1.0)) == 50


def test_distance_sensor_custom_quaternion_and_no_return():
    r = Rig(tilt_deg=45.0)
    ds = [m for m in r.run(0.05) if m.get_type() == "DISTANCE_SENSOR"][-1]
    assert ds.orientation == 100
    # beta = -(90 - 45) deg about body y
    assert ds.quaternion == pytest.approx([0.9238795, 0.0, -0.3826834, 0.0], abs=1e-6)
    assert (ds.min_distance, ds.max_distance) == (20, 7000)
    # on the ground the beam start is at 0 height; flat ground at 45 deg -> distance 0 (< min) or tiny
    r2 = Rig(tilt_deg=45.0, orientation="pitch270")
    r2.takeoff(60.0)  # 60 m at 45 deg -> 84.9 m > 70 m max: no return
    ds = [m for m in r2.run(0.05) if m.get_type() == "DISTANCE_SENSOR"][-1]
    assert ds.orientation == 25
    assert ds.current_distance == 7001 and ds.signal_quality == 1


def test_arming_refused_before_position_estimate_then_accepted():
    # ArduCopter 4.7: any mode change is accepted while disarmed; the position check bites at arming
    r = Rig()
    assert r.cmd(176, 1, 4)[0].result == 0 and r.sim.mode_name == "GUIDED"
    assert "Mode GUIDED" in r.texts()
    ack = r.cmd(400, 1)
    assert ack[0].result == 4  # FAILED
    assert "PreArm: Need Position Estimate" in r.texts()
    st = [m for m in r.seen if m.get_type() == "STATUSTEXT" and m.text.startswith("PreArm")]
    assert st[-1].severity == 2  # CRITICAL
    r.run(1.0)
    assert r.cmd(176, 1, 4)[0].result == 0
    assert r.cmd(400, 1)[0].result == 0 and r.sim.armed
    hb = [m for m in r.run(1.0) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.base_mode == 217 and hb.custom_mode == 4  # docs/mavlink.md §4
    # GCS_MAVLINK_Copter::vehicle_system_status(): STANDBY while land_complete, armed or not; ACTIVE flying
    assert hb.system_status == 3
    assert r.cmd(22, 0, 0, 0, 0, 0, 0, 5.0)[0].result == 0
    hb = [m for m in r.run(1.0) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.system_status == 4 and hb.base_mode == 217


def test_takeoff_while_disarmed_fails_and_auto_disarm():
    r = Rig()
    r.run(1.1)
    r.cmd(176, 1, 4)
    assert r.cmd(22, 0, 0, 0, 0, 0, 0, 40)[0].result == 4  # FAILED
    r.cmd(400, 1)
    r.run(9.5)
    assert r.sim.armed
    r.run(0.6)  # DISARM_DELAY 10 s landed without a take-off
    assert not r.sim.armed


def test_unknown_command_unsupported_and_requests():
    r = Rig()
    assert r.cmd(31000)[0].result == 3
    acks = r.cmd(512, 148)
    assert acks[0].result == 0
    assert any(m.get_type() == "AUTOPILOT_VERSION" for m in r.seen)
    r.cmd(512, 242)
    assert any(m.get_type() == "HOME_POSITION" for m in r.seen)


def test_takeoff_then_position_targets_fly_altitude_and_speed():
    r = Rig()
    r.takeoff(40.0)
    assert r.tr.alt == pytest.approx(40.0, abs=0.3)
    assert r.sim.mode_name == "GUIDED"

    def feed():
        r.posvel(0x0DC0, r.tr.x + 0.1, 45.0, 10.0)

    r.run(8.0, feed)
    assert r.tr.alt == pytest.approx(45.0, abs=1.0)
    assert r.tr.vx == pytest.approx(10.0, abs=0.5)


def test_0x0df3_means_stop_on_ardupilot():
    r = Rig()
    r.takeoff(10.0)
    r.run(6.0, lambda: r.posvel(0x0DC0, r.tr.x + 0.1, 10.0, 10.0))
    assert r.tr.vx > 9.0  # tilt limit 0.2 rad: about 2 m/s^2, so 10 m/s takes ~5 s
    r.run(9.0, lambda: r.posvel(0x0DF3, 0, 10.0, 10.0))  # brakes to its stopping point
    assert abs(r.tr.vx) < 0.5


def test_velocity_stream_stop_guid_timeout_holds():
    r = Rig()
    r.takeoff(10.0)
    r.run(4.0, lambda: r.posvel(0x0DC7, 0, 0, 5.0, 0.0))
    assert r.tr.vx == pytest.approx(5.0, abs=0.5)
    r.run(2.5)  # stream stopped: still flying on the last target until GUID_TIMEOUT (3 s)
    assert r.tr.vx == pytest.approx(5.0, abs=0.5)
    r.run(5.0)
    assert abs(r.tr.vx) < 0.5
    assert r.tr.alt == pytest.approx(10.0, abs=1.0)
    assert any("timeout" in t for t in r.texts())


def test_setpoints_ignored_outside_guided():
    r = Rig()
    r.takeoff(10.0)
    r.cmd(176, 1, 17)  # BRAKE (LOITER would fly the RC throttle, at minimum: a descent)
    x0 = r.tr.x
    r.run(2.0, lambda: r.posvel(0x0DC0, r.tr.x + 0.1, 15.0, 10.0))
    assert abs(r.tr.x - x0) < 0.2 and r.tr.alt == pytest.approx(10.0, abs=0.3)
    assert r.sim.stats["setpoints_ignored"] >= 190


def _attitude(r, thrust):
    r.c.set_attitude_target_send(int(r.sim.t * 1000), 1, 1, 0b111, [1, 0, 0, 0], 0, 0, 0, thrust)


def test_attitude_target_thrust_is_climb_rate_without_guid_options_8():
    r = Rig()
    r.takeoff(10.0)
    r.run(3.0, lambda: _attitude(r, 0.5))
    assert r.tr.alt == pytest.approx(10.0, abs=0.3)
    r.run(3.0, lambda: _attitude(r, 0.8))
    assert r.tr.vz_up == pytest.approx(0.3 * 2 * 2.5, abs=0.2)  # 1.5 m/s climb demand


def test_attitude_target_normalised_thrust_with_guid_options_8():
    r = Rig()
    r.takeoff(10.0)
    r.c.param_set_send(1, 1, b"GUID_OPTIONS", 8, mav.MAV_PARAM_TYPE_INT32)
    pv = [m for m in r.run(0.02) if m.get_type() == "PARAM_VALUE"]
    assert pv and pv[0].param_value == 8
    hover = 1.0 * 9.8 / 100.0
    r.run(3.0, lambda: _attitude(r, hover))
    assert abs(r.tr.vz_up) < 0.05 and r.tr.thrust_n == pytest.approx(9.8)
    bad = r.sim.stats["rejected_attitude"]
    r.c.set_attitude_target_send(0, 1, 1, 0b111, [0.9, 0, 0, 0], 0, 0, 0, 0.5)  # not a unit quaternion
    r.run(0.02)
    assert r.sim.stats["rejected_attitude"] == bad + 1


def test_param_protocol_read_list_and_unknown():
    r = Rig()
    r.c.param_request_read_send(1, 1, b"GUID_TIMEOUT", -1)
    pv = [m for m in r.run(0.02) if m.get_type() == "PARAM_VALUE"]
    assert pv[0].param_id == "GUID_TIMEOUT" and pv[0].param_value == pytest.approx(3.0)
    r.c.param_request_read_send(1, 1, b"NO_SUCH_PARAM", -1)
    assert not [m for m in r.run(0.02) if m.get_type() == "PARAM_VALUE"]
    assert r.sim.stats["unknown_params"] == 1
    r.c.param_request_list_send(1, 1)
    pv = [m for m in r.run(0.02) if m.get_type() == "PARAM_VALUE"]
    names = {m.param_id for m in pv}
    assert {
        "GUID_OPTIONS",
        "GUID_TIMEOUT",
        "DISARM_DELAY",
        "RNGFND1_ORIENT",
        "RNGFND1_MIN",
        "RNGFND1_MAX",
    } <= names
    assert pv[0].param_count == len(pv)


def test_timesync_answered_and_other_systems_ignored():
    r = Rig()
    r.run(0.1)
    r.c.timesync_send(0, 123456)
    ts = [m for m in r.run(0.5) if m.get_type() == "TIMESYNC"]
    assert ts[0].ts1 == 123456 and ts[0].tc1 == 100_000_000  # sim ns when handled
    r.c.command_long_send(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)  # another system
    assert not [m for m in r.run(0.02) if m.get_type() == "COMMAND_ACK"]
    assert r.sim.stats["wrong_target"] == 1


def test_land_descends_and_disarms_on_touchdown():
    r = Rig()
    r.takeoff(10.0)
    r.cmd(176, 1, 9)
    r.run(3.0)
    assert r.tr.vz_up == pytest.approx(-1.0, abs=0.15)
    r.run(9.0)
    assert not r.sim.armed and r.tr.alt == pytest.approx(0.0, abs=0.01)
    assert r.sim.stats["crashes"] == 0


def test_far_position_target_climbs_at_wpnav_speed_up_and_stops_on_it():
    # ArduPilot shapes a position target to WPNAV_SPEED_UP (2.5 m/s): a 30 m jump is no thrust step.
    r = Rig()
    r.takeoff(10.0)
    vmax, amax = -1e9, -1e9
    for _ in range(1600):
        r.run(0.01, lambda: r.posvel(0x0DF8, r.sim.autopilot.home_x, 40.0, 0.0))  # position only
        vmax, amax = max(vmax, r.tr.vz_up), max(amax, r.tr.alt)
    assert 2.4 <= vmax <= 2.5 * 1.05
    assert amax <= 40.5
    assert r.tr.alt == pytest.approx(40.0, abs=0.2)


def test_ardupilot_invalid_position_targets_stop_like_gcs_mavlink_copter():
    # GCS_MAVLINK_Copter::handle_message_set_position_target_local_ned: these are "not valid so stop".
    pos_acc = 0x0C00 | 8 | 16 | 32  # position + acceleration, velocity (and yaw) ignored
    assert interpret_position_target(ARDUPILOT, pos_acc, 5, 10, 40, 0).kind == "stop"
    assert interpret_position_target(ARDUPILOT, 0x0DF8, 5, 10, 40, 0).kind == "pos"  # pos, vel+acc ignored
    force = 0x0C07 | 512  # velocity + force "acceleration"
    assert interpret_position_target(ARDUPILOT, force, 0, 1, 0, 0).kind == "stop"
    assert interpret_position_target(ARDUPILOT, 0x0DC7, 0, float("nan"), 0, 0).kind == "stop"
    assert interpret_position_target(ARDUPILOT, 0x0DC7, 0, 4.0, 0, 0).kind == "vel"


def test_body_ned_position_is_an_offset_on_ardupilot_and_bad_frame_stops():
    r = Rig()
    r.takeoff(10.0)
    x0 = r.tr.x
    feed = lambda: r.c.set_position_target_local_ned_send(  # noqa: E731
        int(r.sim.t * 1000), 1, 1, 8, 0x0DF8, 0.0, 0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0
    )  # BODY_NED, position only: "here" (the vehicle's own position)
    r.run(3.0, feed)
    assert abs(r.tr.x - x0) < 0.5 and r.tr.alt == pytest.approx(10.0, abs=0.5)
    r.run(5.0, lambda: r.posvel(0x0DC0, r.tr.x + 0.1, 10.0, 5.0))
    assert r.tr.vx > 4.0
    r.run(9.0, lambda: r.c.set_position_target_local_ned_send(
        int(r.sim.t * 1000), 1, 1, 21, 0x0DC0, r.tr.x + 0.1, 0, -10.0, 5.0, 0, 0, 0, 0, 0, 0, 0
    ))  # fmt: skip
    assert abs(r.tr.vx) < 0.5  # MAV_FRAME_LOCAL_FRD (21) is not supported: the vehicle stops


def test_mode_requires_position_only_when_armed():
    r = Rig(ekf_delay_s=30.0)
    assert r.cmd(400, 1, 21196)[0].result == 0 and r.sim.armed  # forced: armed in STABILIZE, no estimate
    ack = r.cmd(176, 1, 4)
    assert ack[0].result == 4 and r.sim.mode_name == "STABILIZE"
    st = [m for m in r.seen if m.get_type() == "STATUSTEXT"][-1]
    assert (st.text, st.severity) == ("Mode change to GUIDED failed: requires position", 4)  # WARNING
    assert r.cmd(176, 1, 2)[0].result == 0 and r.sim.mode_name == "ALT_HOLD"  # needs no position
    assert r.cmd(176, 1, 99)[0].result == 4 and r.texts()[-1] == "No such mode 99"


def test_takeoff_disarmed_fails_without_a_text():
    r = Rig()
    r.run(1.1)
    assert r.cmd(176, 1, 4)[0].result == 0
    n = len(r.texts())
    assert r.cmd(22, 0, 0, 0, 0, 0, 0, 10.0)[0].result == 4  # FAILED, as do_user_takeoff returns false
    assert len(r.texts()) == n


def test_ground_station_script_for_the_real_arducopter():
    # A script written against ArduCopter 4.7 SITL: set GUIDED right after boot, then arm in a retry loop
    # (refused with "PreArm: Need Position Estimate" until the EKF has a position), then take off.
    r = Rig(ekf_delay_s=5.0)
    r.run(0.2)
    assert [a.result for a in r.cmd(176, 1, 4)] == [0]  # MAV_RESULT_ACCEPTED at once
    results = []
    for _ in range(20):  # arm, retry every second
        results.append(r.cmd(400, 1)[0].result)
        if results[-1] == 0:
            break
        r.run(0.98)
    assert results[0] == 4 and results[-1] == 0 and r.sim.armed
    assert len(results) == 6  # refused at 0.2, 1.2, 2.2, 3.2 and 4.2 s; accepted at 5.2 s
    assert r.texts().count("PreArm: Need Position Estimate") == 5
    assert r.cmd(22, 0, 0, 0, 0, 0, 0, 10.0)[0].result == 0
    r.run(10.0 / 2.5 + 3)
    assert r.tr.alt == pytest.approx(10.0, abs=0.3) and r.sim.mode_name == "GUIDED"


@pytest.mark.parametrize(
    "name, number, beam",
    [
        ("pitch315", 39, (0.7071068, 0.0, 0.7071068)),
        ("PITCH_315", 39, (0.7071068, 0.0, 0.7071068)),
        ("MAV_SENSOR_ROTATION_PITCH_270", 25, (0.0, 0.0, 1.0)),
        ("none", 0, (1.0, 0.0, 0.0)),
    ],
)
def test_orientation_names_reach_the_companion_as_their_rotation(name, number, beam):
    from companion.ingest import Ingest
    from sitl.cli import build_parser, config_from_args

    cfg = config_from_args(build_parser().parse_args(["--terrain", "flat", "--orientation", name]))
    a, b = pipe_pair()
    sim = Simulator(cfg, [a])
    assert sim.autopilot.params["RNGFND1_ORIENT"] == number  # what ArduPilot is configured with
    ing, got = Ingest(), []
    for _ in range(5):
        sim.step_period()
        while (m := b.recv_msg()) is not None:
            if m.get_type() == "DISTANCE_SENSOR":
                got.append((m.orientation, ing.decode(m)))
    assert got and all(o == number for o, _ in got)
    assert got[-1][1].beam_body == pytest.approx(beam, abs=1e-6)


def test_orientation_unknown_name_is_a_usage_error(capsys):
    from sitl.cli import main

    with pytest.raises(SystemExit) as e:
        main(["--orientation", "yaw90"])
    assert e.value.code == 2 and "--orientation" in capsys.readouterr().err


def test_each_flavor_implements_every_rule():
    # The state machine asks the rules and never branches on the flavor: every rule must exist per flavor.
    import inspect

    from sitl.autopilot.rules import Rules

    rules = [
        n for n, f in vars(Rules).items() if callable(getattr(f, "__func__", f)) and not n.startswith("_")
    ]
    attrs = [n for n in Rules.__annotations__ if not n.startswith("_")]
    assert len(rules) > 15 and "track" in rules and "guided_kind" in attrs
    for flavor in (ARDUPILOT, PX4):
        cls = flavor.rules
        optional = {"note_setpoint"}  # a no-op by default
        if not any(m.kind == "takeoff" for m in flavor.modes):
            optional.add("auto_takeoff_alt")  # asked only in a take-off mode
        if flavor is PX4:
            optional.add("thrust_climb_rate")  # PX4's thrust is always normalised
            optional.add("thrust_boost")  # PX4 flies the body thrust as sent (no angle boost)
            optional.add("hold_climb_rate")  # PX4's hold reads no stick
        for n in rules:
            impl = inspect.getattr_static(cls, n)
            overridden = impl is not inspect.getattr_static(Rules, n)
            assert overridden or n in optional, (flavor.name, n)
        for n in attrs:
            assert hasattr(cls, n), (flavor.name, n)


def _pitch_hold(
    d_nm: float, lag_s: float = 0.0, seconds: float = 3.0, rate=True, angle_p=0.0, th0=0.0, q0=0.0
):
    """The pitch loop holding 0 rad on a rigid body (the realistic quad: Iyy 0.025, 1 N m) with a torque
    ``d_nm`` it does not command and motors of lag ``lag_s``, from pitch ``th0`` at rate ``q0``; returns
    (controller, pitch history)."""
    import math as _m

    from sitl.autopilot.control import AttitudeController

    iyy, dt = 0.025, 0.0025
    ctl = AttitudeController(iyy, 1.0, motor_tau_s=lag_s, angle_p_per_s=angle_p)
    th, q, u_act = th0, q0, 0.0
    hist = []
    for _ in range(int(seconds / dt)):
        u = ctl.update(dt, 0.0, th, q if rate else None)
        a = _m.exp(-dt / lag_s) if lag_s else 0.0
        # exact step of the lagged torque; rate and angle by its average (fine at this step)
        avg = u + (u_act - u) * (lag_s / dt * (1.0 - a) if lag_s else 0.0)
        u_act = u + (u_act - u) * a
        q_new = q + (avg + d_nm) / iyy * dt
        th += 0.5 * (q + q_new) * dt
        q = q_new
        hist.append(th)
    return ctl, hist


def test_the_pitch_integrator_takes_up_a_torque_the_loop_does_not_command():
    # a front rotor at 80 % on the realistic quad: about 0.17 N m nose down
    ctl, hist = _pitch_hold(-0.17, lag_s=0.05)
    assert ctl.integrator == pytest.approx(0.17, rel=0.01)
    # the angle stops where the take-up left it (0.2 rad: the thesis loop has no angle spring; the
    # companion's outer loop commands it back) and stays there
    assert max(abs(h) for h in hist) < 0.25 and abs(hist[-1] - hist[-100]) < 1e-6
    # without it (no rate measured: the thesis's derivative-only loop) the angle runs away
    _, drift = _pitch_hold(-0.17, lag_s=0.05, rate=False)
    assert drift[-1] < -3.0


def test_the_angle_stiffness_levels_an_offset_the_derivative_law_keeps():
    # what a reset in flight leaves (tests/test_reboot.py): pitched over 1.2 rad, still turning at 4 rad/s
    _, kept = _pitch_hold(0.0, lag_s=0.05, seconds=5.0, th0=-1.2, q0=-4.0)
    assert kept[-1] < -1.5 and abs(kept[-1] - kept[-200]) < 1e-3  # the thesis's law: stopped, not levelled
    _, level = _pitch_hold(0.0, lag_s=0.05, seconds=5.0, angle_p=1.0, th0=-1.2, q0=-4.0)
    # s^2 + 5 s + 5 (rate loop kd / iyy = 5 /s, angle_p 1 /s): slowest pole 1.4 /s, so e^-7 of it by 5 s
    assert abs(level[-1]) < 0.01 and min(level) > -2.2
    # the overdamped loop does not overshoot: it comes back from below and stays there
    assert max(level) < 0.01


def test_the_pitch_integrator_is_zero_without_a_disturbance_and_bounded_with_a_large_one():
    ctl, hist = _pitch_hold(0.0, lag_s=0.05)
    assert abs(ctl.integrator) < 1e-9 and max(abs(h) for h in hist) < 1e-9
    ctl, _ = _pitch_hold(0.9, lag_s=0.05, seconds=1.0)  # beyond ATC_RAT_PIT_IMAX (0.5 of 1 N m)
    assert ctl.integrator == pytest.approx(-0.5)
    ctl.reset_integrator()
    assert ctl.integrator == 0.0


# ---------------------------------------------------------------- the RC input and the holds (ArduCopter)
def _rc(r):
    r.cmd(511, 65, 100000)  # SET_MESSAGE_INTERVAL RC_CHANNELS 10 Hz
    return [m for m in r.run(0.3) if m.get_type() == "RC_CHANNELS"][-1]


def test_loiter_flies_the_rc_throttle_at_minimum_down_and_brake_holds():
    # ArduCopter's SITL without a ground station's RC: 8 channels, throttle at RC3_MIN 1000 us (measured);
    # LOITER reads it as a descent at PILOT_SPEED_DN (0: PILOT_SPEED_UP, 250 cm/s), BRAKE reads no stick
    r = Rig()
    r.takeoff(20.0)
    rc = _rc(r)
    assert (rc.chancount, rc.chan3_raw, rc.chan1_raw, rc.rssi) == (8, 1000, 1500, 255)
    r.cmd(176, 1, 5)  # LOITER
    a0 = r.tr.alt
    r.run(4.0)
    assert r.tr.vz_up == pytest.approx(-2.5, abs=0.1) and a0 - r.tr.alt > 7.0
    r.cmd(176, 1, 17)  # BRAKE
    r.run(2.0)
    a1 = r.tr.alt
    r.run(4.0)
    assert abs(r.tr.alt - a1) < 0.1 and abs(r.tr.vz_up) < 0.05


@pytest.mark.parametrize("pwm", [1500, None])
def test_loiter_holds_with_the_throttle_at_mid_stick_or_without_rc(pwm):
    # mid stick is inside THR_DZ's band; without an RC receiver get_pilot_desired_climb_rate is 0
    r = Rig()
    r.sim.autopilot.cfg.rc_throttle_pwm = pwm
    r.takeoff(20.0)
    rc = _rc(r)
    assert rc.chancount == (8 if pwm else 0) and rc.chan3_raw == (pwm or 0)
    r.cmd(176, 1, 5)  # LOITER
    r.run(1.0)
    a0 = r.tr.alt
    r.run(4.0)
    assert abs(r.tr.alt - a0) < 0.1


def test_a_stop_from_cruise_is_braked_within_the_tilt_limit_in_6dof():
    """A position target that steps from 7 m/s to a stop here (the companion's hold) is braked as ArduCopter's
    AC_PosControl shapes its input: the velocity demand ramps at the braking acceleration the position loop
    plans with (``BRAKE_ACCEL_FRACTION`` g tan(tilt limit)), so the vehicle's tilt stays within the limit.
    Before, the demand stepped to zero, the pitch command went to the limit at once and the emulated quad
    (6-DOF, in a crosswind, 20 deg of roll) pitched to 84 deg and flipped."""
    import math

    from sitl.autopilot.core import BRAKE_ACCEL_FRACTION

    r = Rig(physics="full", preset="realistic")
    r.takeoff(20.0)
    tilt = r.sim.preset.tilt_max_rad
    r.run(6.0, lambda: r.posvel(0x0DC0, r.tr.x, 20.0, 7.0))
    assert r.tr.vx == pytest.approx(7.0, abs=0.5)
    stop_x, v0 = r.tr.x, r.tr.vx
    tilts, speeds = [], []

    def hold():
        r.posvel(0x0DC0, stop_x, 20.0, 0.0)
        tilts.append(math.hypot(r.tr.pitch, r.tr.roll))
        speeds.append(r.tr.vx)

    r.run(6.0, hold)
    a_max = BRAKE_ACCEL_FRACTION * 9.81 * math.tan(tilt)
    assert max(tilts) <= tilt + math.radians(3.0), (math.degrees(max(tilts)), math.degrees(tilt))
    # the ramp: no faster than the planned braking over any 0.5 s (50 periods), and it does stop
    worst = max((speeds[k] - speeds[k + 50]) / 0.5 for k in range(len(speeds) - 50))
    assert worst <= 1.1 * a_max, (worst, a_max)
    assert abs(r.tr.vx) < 0.3 and r.tr.alt == pytest.approx(20.0, abs=1.0)
    assert r.tr.x - stop_x <= v0 * v0 / (2 * a_max) + 3.0  # past the stop by the braking distance at most

"""PX4-flavor behaviour (docs/mavlink.md §4: what a real PX4 v1.17 SITL does), over the in-memory pipe."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import pytest

from companion.link.memory import pipe_pair
from sitl.autopilot.flavors import PX4, interpret_position_target
from sitl.sim import SimConfig, Simulator

OFFBOARD = (1, 6, 0)  # DO_SET_MODE params: custom, main 6
LOITER = (1, 4, 3)  # AUTO.LOITER


class Rig:
    def __init__(self, **cfg):
        cfg.setdefault("terrain", "flat")
        cfg.setdefault("noise", "none")
        self.a, self.b = pipe_pair()
        self.sim = Simulator(SimConfig(flavor="px4", **cfg), [self.a])
        self.c = self.b.mav
        self.seen: list = []

    def run(self, seconds, each=None):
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
        return [m.result for m in self.run(wait) if m.get_type() == "COMMAND_ACK" and m.command == command]

    def texts(self):
        return [m.text for m in self.seen if m.get_type() == "STATUSTEXT"]

    def sp(self, alt=10.0, vx=0.0, mask=0x0DE3):
        """z + vx + vy (vy = 0): valid for PX4's position controller."""
        self.c.set_position_target_local_ned_send(
            int(self.sim.t * 1000), 1, 1, 1, mask, 0, 0, -alt, vx, 0, 0, 0, 0, 0, 0, 0
        )

    @property
    def tr(self):
        return self.sim.truth


def _airborne(r: Rig, alt=10.0):
    r.run(1.1)
    r.c.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", alt, 9)
    assert r.cmd(400, 1) == [0]
    assert r.cmd(22, 0, 0, 0, 0, 0, 0, float("nan")) == [0]
    r.run(alt / 1.5 + 3)
    assert r.sim.mode_name == "AUTO.LOITER"
    assert r.tr.alt == pytest.approx(alt, abs=0.3)


def test_px4_heartbeat_identity():
    r = Rig()
    hb = [m for m in r.run(0.05) if m.get_type() == "HEARTBEAT"][0]
    assert (hb.type, hb.autopilot, hb.custom_mode) == (2, 12, 3 << 16)  # POSCTL at boot


def test_do_set_mode_answers_twice():
    r = Rig()
    r.run(1.1)
    assert r.cmd(176, *LOITER) == [0, 0]  # receiver ACCEPTED, then the commander's ACCEPTED
    hb = [m for m in r.run(1.0) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.custom_mode == 0x03040000


def test_offboard_refused_in_air_without_stream_then_accepted_after_stream():
    r = Rig()
    _airborne(r)
    assert r.cmd(176, *OFFBOARD) == [0, 1]  # ACCEPTED, then TEMPORARILY_REJECTED
    assert "Switching to Offboard is currently not available" in r.texts()
    assert r.sim.mode_name == "AUTO.LOITER"
    r.run(0.5, lambda: r.sp(10.0))  # 100 Hz stream for 0.5 s > 0.3 s
    r.c.command_long_send(1, 1, 176, 0, *OFFBOARD, 0, 0, 0, 0)
    acks = [m.result for m in r.run(0.02, lambda: r.sp(10.0)) if m.get_type() == "COMMAND_ACK"]
    assert acks == [0, 0] and r.sim.mode_name == "OFFBOARD"
    hb = [m for m in r.run(1.0, lambda: r.sp(10.0, 3.0)) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.custom_mode == 0x00060000
    # per-axis: z + vx + vy (0x0DE3) flies z and vx on PX4
    r.run(3.0, lambda: r.sp(12.0, 3.0))
    assert r.tr.vx == pytest.approx(3.0, abs=0.3) and r.tr.alt == pytest.approx(12.0, abs=0.5)


def test_arming_in_offboard_needs_a_stream_on_the_ground():
    r = Rig()
    r.run(1.1)
    assert r.cmd(176, *OFFBOARD) == [0, 0]  # accepted as a mode on the ground
    assert r.cmd(400, 1) == [1]  # TEMPORARILY_REJECTED
    # 51 characters: sent in two STATUSTEXT chunks (id != 0, chunk_seq 0 and 1)
    assert "".join(r.texts()[-2:]) == "Arming denied: Resolve system health failures first"
    r.run(1.1, lambda: r.sp(5.0))
    r.c.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    acks = [m.result for m in r.run(0.02, lambda: r.sp(5.0)) if m.get_type() == "COMMAND_ACK"]
    assert acks == [0] and r.sim.armed
    r.run(5.0, lambda: r.sp(5.0))
    assert r.tr.alt == pytest.approx(5.0, abs=0.3)  # and the setpoint is flown


def test_offboard_loss_failsafe_rtl():
    r = Rig()
    _airborne(r)
    r.run(0.5, lambda: r.sp(10.0))
    r.c.command_long_send(1, 1, 176, 0, *OFFBOARD, 0, 0, 0, 0)
    r.run(1.0, lambda: r.sp(10.0))
    assert r.sim.mode_name == "OFFBOARD"
    t_stop = r.sim.t
    t_fs = None
    for _ in range(200):
        r.run(0.01)
        if r.sim.mode_name != "OFFBOARD":
            t_fs = r.sim.t
            break
    assert t_fs is not None and 1.0 <= t_fs - t_stop <= 1.5  # COM_OF_LOSS_T = 1 s
    assert r.sim.mode_name == "AUTO.RTL"
    assert any(t.startswith("Failsafe activated") for t in r.texts())
    hb = [m for m in r.run(1.0) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.custom_mode == 0x05040000 and hb.system_status == 5  # CRITICAL while in failsafe


def test_offboard_loss_action_param_land():
    r = Rig()
    _airborne(r)
    r.c.param_set_send(1, 1, b"COM_OBL_RC_ACT", struct_int(4), 6)  # PX4 sends ints bytewise
    pv = [m for m in r.run(0.02) if m.get_type() == "PARAM_VALUE"]
    assert pv and struct_float_to_int(pv[0].param_value) == 4
    r.run(0.5, lambda: r.sp(10.0))
    r.c.command_long_send(1, 1, 176, 0, *OFFBOARD, 0, 0, 0, 0)
    r.run(0.5, lambda: r.sp(10.0))
    r.run(1.5)
    assert r.sim.mode_name == "AUTO.LAND"


def struct_int(v: int) -> float:
    import struct

    return struct.unpack("<f", struct.pack("<i", v))[0]


def struct_float_to_int(f: float) -> int:
    import struct

    return struct.unpack("<i", struct.pack("<f", f))[0]


# ---------------------------------------------------------------- far position targets (the take-off flyaway)
def sp_dc3(r: Rig, alt: float, vx: float = 0.0, vz_up: float = 0.0, mask: int = 0x0DC3) -> None:
    """The companion's PX4 setpoint: z + vx + vy + vz used (0x0DC3, vy = 0), x/y/accel/yaw ignored."""
    r.c.set_position_target_local_ned_send(
        int(r.sim.t * 1000), 1, 1, 1, mask, 0, 0, -alt, vx, 0, -vz_up, 0, 0, 0, 0, 0
    )


def _fly_and_watch(r: Rig, seconds: float, each) -> tuple[float, float, float]:
    """(max climb m/s, min climb m/s, max altitude m) seen at the physics rate's telemetry (every period)."""
    vmax, vmin, amax = -1e9, 1e9, -1e9
    for _ in range(int(round(seconds / 0.01))):
        r.run(0.01, each)
        tr = r.tr
        vmax, vmin, amax = max(vmax, tr.vz_up), min(vmin, tr.vz_up), max(amax, tr.alt)
    return vmax, vmin, amax


def test_offboard_position_takeoff_to_40m_climbs_at_mpc_z_vel_max_up_without_overshoot():
    # Reported flyaway: the 40 m take-off setpoint reached the altitude PID as a step (36 m climbed in 1 s).
    # PX4 turns a position error into a velocity demand limited to MPC_Z_VEL_MAX_UP (3 m/s).
    r = Rig()
    r.run(1.1)
    assert r.cmd(176, *OFFBOARD) == [0, 0]
    r.run(1.1, lambda: sp_dc3(r, 40.0))
    r.c.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    r.run(0.02, lambda: sp_dc3(r, 40.0))
    assert r.sim.armed
    vmax, vmin, amax = _fly_and_watch(r, 4.0, lambda: sp_dc3(r, 40.0))
    assert 2.9 <= vmax <= 3.0 * 1.05  # at the limit, not 40 m/s
    assert r.tr.alt == pytest.approx(3.0 * 4.0 - 1.0, abs=1.0)  # ~1 s of lift-off, then 3 m/s
    vmax2, vmin2, amax2 = _fly_and_watch(r, 16.0, lambda: sp_dc3(r, 40.0))
    assert max(vmax, vmax2) <= 3.0 * 1.05
    assert amax2 <= 40.5  # braked onto the target (sqrt profile): no overshoot
    assert r.tr.alt == pytest.approx(40.0, abs=0.2) and abs(r.tr.vz_up) < 0.1


def test_offboard_position_target_from_hover_up_and_down_within_limits():
    r = Rig()
    _airborne(r, 10.0)
    r.run(0.5, lambda: sp_dc3(r, 10.0))
    r.c.command_long_send(1, 1, 176, 0, *OFFBOARD, 0, 0, 0, 0)
    r.run(0.5, lambda: sp_dc3(r, 10.0))
    assert r.sim.mode_name == "OFFBOARD"
    vmax, _, amax = _fly_and_watch(r, 14.0, lambda: sp_dc3(r, 40.0))
    assert vmax <= 3.0 * 1.05 and amax <= 40.5
    assert r.tr.alt == pytest.approx(40.0, abs=0.2)
    # down: MPC_Z_VEL_MAX_DN, 1.5 m/s as real PX4 1.17 reports it (docs/conformance.md)
    _, vmin, _ = _fly_and_watch(r, 5.0, lambda: sp_dc3(r, 30.0))
    assert -1.5 * 1.05 <= vmin <= -1.5 * 0.95
    assert r.tr.alt == pytest.approx(40.0 - 1.5 * 5.0, abs=0.5)
    r.run(7.0, lambda: sp_dc3(r, 30.0))
    assert r.tr.alt == pytest.approx(30.0, abs=0.2)


def test_offboard_consistent_moving_target_is_tracked_as_sent():
    # A stream whose altitude moves at its own climb rate (the companion's) is not delayed by the shaping.
    r = Rig()
    _airborne(r, 10.0)
    r.run(0.5, lambda: sp_dc3(r, 10.0))
    r.c.command_long_send(1, 1, 176, 0, *OFFBOARD, 0, 0, 0, 0)
    r.run(0.5, lambda: sp_dc3(r, 10.0))
    t0 = r.sim.t
    r.run(4.0, lambda: sp_dc3(r, 10.0 + 2.0 * (r.sim.t - t0), 0.0, 2.0))
    ref = r.sim.autopilot._alt_ref
    assert ref == pytest.approx(10.0 + 2.0 * (r.sim.t - t0), abs=0.03)  # the reference is the target
    assert r.tr.vz_up == pytest.approx(2.0, abs=0.05)
    assert r.tr.alt == pytest.approx(ref, abs=0.1)


def test_heartbeat_flags_follow_px4_vehicle_control_mode():
    # HEARTBEAT.hpp + commander control_mode.cpp: POSCTL manual+attitude, AUTO.* auto, OFFBOARD attitude only.
    r = Rig()
    hb = [m for m in r.run(0.05) if m.get_type() == "HEARTBEAT"][-1]
    assert (hb.base_mode, hb.system_status) == (1 | 64 | 16, 3)  # POSCTL, disarmed: STANDBY
    _airborne(r, 10.0)
    hb = [m for m in r.run(1.0) if m.get_type() == "HEARTBEAT"][-1]
    assert (hb.base_mode, hb.system_status) == (1 | 4 | 8 | 16 | 128, 4)  # AUTO.LOITER armed: ACTIVE
    r.run(0.5, lambda: sp_dc3(r, 10.0))
    r.c.command_long_send(1, 1, 176, 0, *OFFBOARD, 0, 0, 0, 0)
    hb = [m for m in r.run(1.0, lambda: sp_dc3(r, 10.0)) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.custom_mode == 0x00060000 and hb.base_mode == 1 | 16 | 128  # OFFBOARD: no AUTO, no GUIDED


# ---------------------------------------------------------------- PX4's position-controller input check
@pytest.mark.parametrize(
    "mask, valid",
    [
        (0x0DF3, False),  # z + vx: vx without vy
        (0x0DD3, False),  # z + vx + vz: vx without vy (the companion's old mask)
        (0x0DC3, True),  # z + vx + vy + vz
        (0x0DE3, True),  # z + vx + vy
        (0x0DC0, True),  # x y z + vx vy vz
        (0x0DF8, True),  # x y z
        (0x0DC7, True),  # vx vy vz
        (0x0DFB, False),  # z only: x and y have nothing
        (0x0DF9, False),  # y + z: a position without its pair
        (0x0C3B, True),  # z + ax ay (+ az): acceleration pairs count
        (0x0CBB, False),  # z + ax + az: ax without ay
    ],
)
def test_px4_input_check_every_axis_and_xy_pairs(mask, valid):
    from sitl.autopilot.px4 import px4_input_valid

    assert px4_input_valid(mask, 0, 0, -10, 1, 0, 0, 0, 0, 0) is valid
    kind = interpret_position_target(PX4, mask, 0, 1, 10, 0, y=0, vy=0).kind
    assert kind == ("axes" if valid else "invalid")


def test_px4_input_check_nan_field_is_unset():
    from sitl.autopilot.px4 import px4_input_valid

    nan = float("nan")
    assert not px4_input_valid(0x0DC3, 0, 0, -10, 1, nan, 0, 0, 0, 0)  # vy used but NaN: vx without vy
    assert px4_input_valid(0x0DC3, 0, 0, -10, nan, nan, 0, 0, 0, 0) is False  # x/y: no setpoint at all


def test_invalid_takeoff_setpoint_is_armed_but_not_flown(caplog):
    # Real PX4 1.17 SIH: OFFBOARD, armed, 0x0DD3 take-off setpoint streamed -> "invalid setpoints",
    # "Failsafe: stop and wait": the vehicle sits on the ground. The same stream with vy (0x0DC3) flies.
    r = Rig()
    r.run(1.1)
    assert r.cmd(176, *OFFBOARD) == [0, 0]
    r.run(1.1, lambda: sp_dc3(r, 40.0, mask=0x0DD3))
    r.c.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    caplog.clear()
    with caplog.at_level("WARNING", logger="sitl.autopilot.px4"):
        r.run(5.0, lambda: sp_dc3(r, 40.0, mask=0x0DD3))
    assert r.sim.armed and r.sim.mode_name == "OFFBOARD"
    assert r.tr.alt == pytest.approx(0.0, abs=0.01) and r.sim.stats["invalid_setpoints"] >= 500
    warned = [rec.getMessage() for rec in caplog.records]
    # rate-limited like PX4's (every 2 s): 5 s -> 3 pairs
    assert warned.count("invalid setpoints") == 3 and warned.count("Failsafe: stop and wait") == 3
    # PX4_WARN goes to the console and the ulog, not to STATUSTEXT
    assert not any("invalid setpoints" in t or "stop and wait" in t for t in r.texts())
    r.run(4.0, lambda: sp_dc3(r, 40.0))
    assert r.tr.alt > 5.0 and r.tr.vz_up > 2.5  # valid: climbs at MPC_Z_VEL_MAX_UP


def test_invalid_setpoint_in_flight_stops_and_waits_after_200ms():
    r = Rig()
    _airborne(r, 10.0)
    r.run(0.5, lambda: r.sp(10.0))
    r.c.command_long_send(1, 1, 176, 0, *OFFBOARD, 0, 0, 0, 0)
    r.run(6.0, lambda: r.sp(10.0, 5.0))
    assert r.sim.mode_name == "OFFBOARD" and r.tr.vx == pytest.approx(5.0, abs=0.3)
    r.run(0.15, lambda: r.sp(14.0, 5.0, mask=0x0DF3))  # invalid: the last valid one is still flown
    assert r.tr.vx == pytest.approx(5.0, abs=0.3)
    r.run(8.0, lambda: r.sp(14.0, 5.0, mask=0x0DF3))  # then "stop and wait": no climb to 14 m, stopped
    assert abs(r.tr.vx) < 0.2 and r.tr.alt == pytest.approx(10.0, abs=0.5)
    assert r.sim.mode_name == "OFFBOARD"  # not a mode change: the stream keeps offboard alive


# ---------------------------------------------------------------- what PX4 sends outside pymavlink's dialect
def _unknown_frames(msgs):
    out = {}
    for m in msgs:
        if m.get_type().startswith("UNKNOWN_"):
            out.setdefault(int(m.get_type().split("_")[1]), []).append(bytes(m.data))
    return out


def test_px4_sends_link_node_status_time_estimate_events_as_raw_frames():
    from pathlib import Path

    from pymavlink.generator import mavcrc, mavparse

    xml = mavparse.MAVXML(str(Path(__file__).with_name("px4_extra_messages.xml")), mavparse.PROTOCOL_2_0)
    spec = {m.id: m for m in xml.message}
    r = Rig()
    r.cmd(176, *LOITER)  # refused before the EKF: a STATUSTEXT, and an EVENT with it
    r.run(2.98)
    got = r.seen
    frames = _unknown_frames(got)
    # 1 Hz each over 3 s; one EVENT per STATUSTEXT
    assert {mid: len(f) for mid, f in frames.items() if mid != 410} == {8: 3, 380: 3, 411: 3}
    texts = [m for m in got if m.get_type() == "STATUSTEXT"]
    assert len(frames[410]) == 1 and len(texts) == 2  # one 51-character text: two STATUSTEXT chunks
    for mid, fs in frames.items():
        m = spec[mid]
        for f in fs:
            assert f[0] == 0xFD and (f[7] | f[8] << 8 | f[9] << 16) == mid and (f[5], f[6]) == (1, 1)
            crc = mavcrc.x25crc(f[1:-2])
            crc.accumulate(bytes((m.crc_extra,)))
            assert crc.crc == f[-2] | f[-1] << 8  # CRC_EXTRA as the XML defines the message
            assert f[1] <= m.wire_length  # MAVLink 2 payload, trailing zeros stripped
    ev = frames[410][-1]
    payload = ev[10:-2] + bytes(53 - ev[1])
    import struct

    eid, ev_ms, seq, dcomp, dsys, levels = struct.unpack_from("<IIHBBB", payload)
    assert seq == 1 and (dcomp, dsys) == (0, 0) and levels == 0x22  # CRITICAL (2), internal and external
    assert ev_ms == 10  # sent (and stamped) in the first period, with its STATUSTEXT


@pytest.mark.parametrize("alt, cm", [(None, 0), (30.0, 3000), (120.0, 65535)])
def test_px4_sih_rangefinder_conventions(alt, cm):
    # PX4 1.17 SIH: DISTANCE_SENSOR 10 Hz unasked, orientation 25 (down), type 0, min 0, max 10000 cm,
    # quaternion zeros, the true height; 0 on the ground, 65535 above its maximum.
    from sitl.cli import build_parser, config_from_args

    argv = ["--flavor", "px4", "--terrain", "flat", "--noise", "none", "--rangefinder", "px4-sih"]
    if alt is not None:
        argv += ["--start-airborne", "--start-alt", str(alt)]
    a, b = pipe_pair()
    sim = Simulator(config_from_args(build_parser().parse_args(argv)), [a])
    got = []
    for _ in range(100):
        sim.step_period()
        while (m := b.recv_msg()) is not None:
            got.append(m)
    ds = [m for m in got if m.get_type() == "DISTANCE_SENSOR"]
    assert len(ds) == 10  # 1 s at 10 Hz
    d = ds[-1]
    assert (d.orientation, d.type, d.min_distance, d.max_distance) == (25, 0, 0, 10000)
    assert list(d.quaternion) == [0.0, 0.0, 0.0, 0.0]
    assert d.current_distance == pytest.approx(cm, abs=2)

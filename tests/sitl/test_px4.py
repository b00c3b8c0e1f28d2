"""PX4-flavor behaviour (MAVLINK.md §9: what a real PX4 v1.17 SITL does), over the in-memory pipe."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import pytest

from companion.link.memory import pipe_pair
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

    def sp(self, alt=10.0, vx=0.0):
        self.c.set_position_target_local_ned_send(
            int(self.sim.t * 1000), 1, 1, 1, 0x0DF3, 0, 0, -alt, vx, 0, 0, 0, 0, 0, 0, 0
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
    # per-axis: 0x0DF3 flies z + vx on PX4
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
def sp_dd3(r: Rig, alt: float, vx: float = 0.0, vz_up: float = 0.0) -> None:
    """The companion's PX4 setpoint: z + vx + vz used (0x0DD3), x/y/vy/accel/yaw ignored."""
    r.c.set_position_target_local_ned_send(
        int(r.sim.t * 1000), 1, 1, 1, 0x0DD3, 0, 0, -alt, vx, 0, -vz_up, 0, 0, 0, 0, 0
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
    r.run(1.1, lambda: sp_dd3(r, 40.0))
    r.c.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    r.run(0.02, lambda: sp_dd3(r, 40.0))
    assert r.sim.armed
    vmax, vmin, amax = _fly_and_watch(r, 4.0, lambda: sp_dd3(r, 40.0))
    assert 2.9 <= vmax <= 3.0 * 1.05  # at the limit, not 40 m/s
    assert r.tr.alt == pytest.approx(3.0 * 4.0 - 1.0, abs=1.0)  # ~1 s of lift-off, then 3 m/s
    vmax2, vmin2, amax2 = _fly_and_watch(r, 16.0, lambda: sp_dd3(r, 40.0))
    assert max(vmax, vmax2) <= 3.0 * 1.05
    assert amax2 <= 40.5  # braked onto the target (sqrt profile): no overshoot
    assert r.tr.alt == pytest.approx(40.0, abs=0.2) and abs(r.tr.vz_up) < 0.1


def test_offboard_position_target_from_hover_up_and_down_within_limits():
    r = Rig()
    _airborne(r, 10.0)
    r.run(0.5, lambda: sp_dd3(r, 10.0))
    r.c.command_long_send(1, 1, 176, 0, *OFFBOARD, 0, 0, 0, 0)
    r.run(0.5, lambda: sp_dd3(r, 10.0))
    assert r.sim.mode_name == "OFFBOARD"
    vmax, _, amax = _fly_and_watch(r, 14.0, lambda: sp_dd3(r, 40.0))
    assert vmax <= 3.0 * 1.05 and amax <= 40.5
    assert r.tr.alt == pytest.approx(40.0, abs=0.2)
    _, vmin, _ = _fly_and_watch(r, 5.0, lambda: sp_dd3(r, 30.0))  # down: MPC_Z_VEL_MAX_DN (1 m/s)
    assert -1.0 * 1.05 <= vmin <= -0.95
    assert r.tr.alt == pytest.approx(40.0 - 1.0 * 5.0, abs=0.5)
    r.run(7.0, lambda: sp_dd3(r, 30.0))
    assert r.tr.alt == pytest.approx(30.0, abs=0.2)


def test_offboard_consistent_moving_target_is_tracked_as_sent():
    # A stream whose altitude moves at its own climb rate (the companion's) is not delayed by the shaping.
    r = Rig()
    _airborne(r, 10.0)
    r.run(0.5, lambda: sp_dd3(r, 10.0))
    r.c.command_long_send(1, 1, 176, 0, *OFFBOARD, 0, 0, 0, 0)
    r.run(0.5, lambda: sp_dd3(r, 10.0))
    t0 = r.sim.t
    r.run(4.0, lambda: sp_dd3(r, 10.0 + 2.0 * (r.sim.t - t0), 0.0, 2.0))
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
    r.run(0.5, lambda: sp_dd3(r, 10.0))
    r.c.command_long_send(1, 1, 176, 0, *OFFBOARD, 0, 0, 0, 0)
    hb = [m for m in r.run(1.0, lambda: sp_dd3(r, 10.0)) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.custom_mode == 0x00060000 and hb.base_mode == 1 | 16 | 128  # OFFBOARD: no AUTO, no GUIDED

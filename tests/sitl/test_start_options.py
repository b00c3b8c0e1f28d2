"""SITL research options: the thesis's airborne start (B.1 Xp) and the unclamped thrust ("without input
constraints"), over the in-memory MAVLink pipe."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.link.memory import pipe_pair
from sitl import cli
from sitl.dynamics import load_preset, make_model
from sitl.sim import SimConfig, Simulator


def _rig(**cfg):
    cfg.setdefault("terrain", "flat")
    cfg.setdefault("noise", "none")
    a, b = pipe_pair()
    return Simulator(SimConfig(**cfg), [a]), b


def _run(sim, b, seconds, each=None):
    got = []
    for _ in range(int(round(seconds / 0.01))):
        if each is not None:
            each()
        sim.step_period()
        while (m := b.recv_msg()) is not None:
            got.append(m)
    return got


def _attitude(sim, b, thrust):
    b.mav.set_attitude_target_send(int(sim.t * 1000), 1, 1, 0b111, [1, 0, 0, 0], 0, 0, 0, thrust)


def test_airborne_start_is_the_thesis_initial_state_and_cruises_until_a_setpoint():
    sim, b = _rig(start_airborne=True, start_alt_m=40.0, start_vx_mps=10.0)
    tr = sim.truth
    assert (tr.x, tr.alt, tr.vx, tr.vz_up, tr.pitch) == (0.0, 40.0, 10.0, 0.0, 0.0)
    assert tr.thrust_n == pytest.approx(9.8)  # m g: trimmed
    assert sim.armed and sim.mode_name == "GUIDED" and not sim.landed
    got = _run(sim, b, 1.0)
    assert sim.truth.alt == pytest.approx(40.0, abs=0.01)
    assert sim.truth.x == pytest.approx(10.0, abs=0.05)
    assert sim.truth.vx == pytest.approx(10.0, abs=0.01)
    ext = [m for m in got if m.get_type() == "EXTENDED_SYS_STATE"]
    hb = [m for m in got if m.get_type() == "HEARTBEAT"]
    assert ext and ext[-1].landed_state == 2  # MAV_LANDED_STATE_IN_AIR: a companion engages at once
    assert hb and hb[-1].custom_mode == 4 and hb[-1].base_mode & 128  # GUIDED, armed


def test_airborne_start_altitude_is_above_the_terrain_at_start_x():
    sim, _ = _rig(terrain="ramp", start_x=60.0, start_airborne=True, start_alt_m=25.0)
    h = sim.terrain.height(60.0)
    assert h > 0.0
    assert sim.truth.alt == pytest.approx(h + 25.0) and sim.truth.x == 60.0


def test_airborne_px4_starts_in_offboard_and_its_loss_clock_runs_from_boot():
    sim, b = _rig(flavor="px4", start_airborne=True, start_vx_mps=10.0)
    assert sim.mode_name == "OFFBOARD" and sim.armed
    _run(sim, b, 0.9)
    assert sim.mode_name == "OFFBOARD"  # within COM_OF_LOSS_T (1 s) of boot
    _run(sim, b, 0.2)
    assert sim.mode_name == "AUTO.RTL"  # no setpoint: the usual offboard-loss failsafe
    sim, b = _rig(flavor="px4", start_airborne=True, start_vx_mps=10.0)
    _run(sim, b, 3.0, lambda: _attitude(sim, b, 0.098))  # a stream from the start keeps OFFBOARD
    assert sim.mode_name == "OFFBOARD"
    assert sim.truth.alt == pytest.approx(40.0, abs=0.05)  # 0.098 x 100 N = m g


def test_negative_thrust_decelerates_a_climb_faster_than_free_fall_only_without_limits():
    g = 9.8
    for limits, expect in ((False, -(0.2 * 100.0) / 1.0 - g), (True, -g)):
        sim, b = _rig(start_airborne=True, thrust_limits=limits)
        sim.model.trim(40.0, 0.0)
        s = sim.model.state
        sim.model.state = (s[0], s[1], s[2], s[3], 5.0, *s[5:])  # climbing at 5 m/s
        b.mav.param_set_send(1, 1, b"GUID_OPTIONS", 8, mav.MAV_PARAM_TYPE_INT32)  # thrust as thrust
        _run(sim, b, 0.02)
        v0, t0 = sim.truth.vz_up, sim.t
        _run(sim, b, 0.2, lambda s=sim, c=b: _attitude(s, c, -0.2))  # -20 N: only the thesis model applies it
        accel = (sim.truth.vz_up - v0) / (sim.t - t0)
        assert accel == pytest.approx(expect, rel=0.05)
        assert sim.truth.thrust_n == pytest.approx(-20.0 if not limits else 0.0)


def test_planar_model_without_limits_applies_any_thrust_and_full_model_refuses():
    p = load_preset("thesis")
    m = make_model("planar", p, alt=40.0, thrust_limits=False)
    m.step(0.0025, 150.0)
    assert m.truth.thrust_n == 150.0  # above thrust_max_n = 100
    clamped = make_model("planar", p, alt=40.0)
    clamped.step(0.0025, 150.0)
    assert clamped.truth.thrust_n == 100.0
    with pytest.raises(ValueError, match="planar"):
        make_model("full", p, thrust_limits=False)
    full = make_model("full", p)
    full.trim(40.0, 3.0)
    assert full.truth.thrust_n == pytest.approx(9.8) and full.truth.vx == 3.0


def test_cli_options_reach_the_config():
    a = cli.build_parser().parse_args(["--start-airborne", "--start-alt", "30", "--start-vx", "10"])
    c = cli.config_from_args(a)
    assert (c.start_airborne, c.start_alt_m, c.start_vx_mps, c.thrust_limits) == (True, 30.0, 10.0, True)
    c = cli.config_from_args(cli.build_parser().parse_args(["--no-thrust-limits"]))
    assert c.thrust_limits is False and c.start_airborne is False
    with pytest.raises(SystemExit):
        cli.main(["--no-thrust-limits", "--physics", "full"])

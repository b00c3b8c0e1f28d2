"""Loopback flights: SITL + companion over real MAVLink (in-memory pipe in lockstep, and UDP processes).

Every planner x controller flies the thesis ``step`` scenario (5 m step on 50-80 m, 40 m clearance,
10 m/s, 45 deg beam, thesis airframe, 110 m). The bounds come from the scenario's geometry:

* ``hold_rms`` -- the clearance error of *not following at all* (holding c* above the start):
  the RMS of h(x) over the same window. Following the terrain is only worth it below that
  (the thesis's whole claim), so every method must beat it.
* A purely reactive method meets the 5 m step face with its clearance 5 m short, so no
  method may dip below c* - 5 m (minus the rangefinder's 0.5 m noise). A look-ahead
  planner (qp) starts climbing before the face and keeps at least c* - 3 m.
* The thesis replicas are flown as the thesis did in its tables: the ideal (noise-free) sensor and
  the vehicle's whole thrust range (``bounded_authority=False``: its PID and LQI have no anti-windup and
  were tuned for 0-100 N; within the companion's +-6 m/s^2 around hover they wind up and undershoot the
  step by up to 16 m). Our planner flies with the thesis's +-0.5 m noise and bounded authority.
"""

from __future__ import annotations

import numpy as np
import pytest

from companion.log.reader import read_json_topic
from tools.fly import Scenario, fly

pytestmark = pytest.mark.loopback

# take-off is not the subject here (tests/test_takeoff_*.py, the UDP and PX4 flights below fly it): start
# as the thesis did, airborne at the clearance and the asked speed, and log no messages
AIR = {"start": "airborne", "log_messages": False}
STEP_M = 5.0
NOISE_M = 0.5
REPLICAS = ["gaussian", "cubic", "linear", "mpc_path", "none"]
ATTITUDE_CONTROLLERS = ["pid", "lqi", "mpc"]


def hold_rms(result) -> float:
    """RMS clearance error of holding the start altitude over the evaluated window."""
    rows = read_json_topic(result.truth_log, "/truth")
    sel = [
        r["terrain"]
        for r in rows
        if (result.engage_t is None or r["t"] >= result.engage_t)
        and 0.0 <= r["x"] <= result.scenario.distance_m
    ]
    return float(np.sqrt(np.mean(np.square(sel))))


def check_common(res, margin_m: float = NOISE_M) -> None:
    m = res.metrics
    assert res.status.startswith("done: holding"), res.status
    assert not m["crash"]
    assert m["distance_m"] > 0.95 * res.scenario.distance_m
    assert m["min_clear"] >= res.scenario.clearance_m - STEP_M - margin_m, m


@pytest.mark.parametrize("controller", ["lqi", "mpc"])
@pytest.mark.parametrize("planner", REPLICAS)
def test_thesis_replicas_follow_the_step(tmp_path, planner, controller):
    scn = Scenario(planner=planner, controller=controller, noise="none", bounded_authority=False, **AIR)
    res = fly(scn, out_dir=tmp_path)
    check_common(res)
    assert res.metrics["rms_err"] < hold_rms(res), (res.metrics, hold_rms(res))


@pytest.mark.parametrize("planner", REPLICAS)
def test_thesis_replicas_with_pid(tmp_path, planner):
    # B.4 differentiates the error, so a reference that steps up by 5 m saturates the thrust and the
    # vehicle overshoots (the thesis's Fig. 4.4 shows the constrained PID overshooting too), and it
    # cannot come down faster than free fall. Bound: the overshoot stays within one more step height
    # (max_err < 2 x 5 m) and the error within 1.5x that of not following at all. Its pitch excursion at
    # the face turns the beam past the ground for about 1 s (sensor_lost), where the companion holds the
    # highest known terrain + safe clearance (not the overshooting vehicle's altitude): 1 m more of dip
    # (gaussian: 34.2 m).
    res = fly(
        Scenario(planner=planner, controller="pid", noise="none", bounded_authority=False, **AIR),
        out_dir=tmp_path,
    )
    check_common(res, margin_m=1.0)
    assert res.metrics["max_err"] < 2 * STEP_M, res.metrics
    assert res.metrics["rms_err"] < 1.5 * hold_rms(res), (res.metrics, hold_rms(res))


@pytest.mark.parametrize("controller", ["pid", "mpc"])
def test_qp_looks_ahead(tmp_path, controller):
    res = fly(Scenario(planner="qp", controller=controller, **AIR), out_dir=tmp_path)
    check_common(res)
    m = res.metrics
    assert m["min_clear"] >= res.scenario.clearance_m - 3.0, m
    assert m["rms_err"] < 0.7 * hold_rms(res), (m, hold_rms(res))


def test_qp_with_lqi(tmp_path):
    # The thesis (Sec. 4.4) finds LQI slow to track; it still must beat holding altitude.
    res = fly(Scenario(planner="qp", controller="lqi", **AIR), out_dir=tmp_path)
    check_common(res)
    assert res.metrics["rms_err"] < hold_rms(res), (res.metrics, hold_rms(res))


def test_same_seed_same_metrics(tmp_path):
    scn = Scenario(planner="qp", controller="mpc", seed=7, **AIR)
    a = fly(scn, out_dir=tmp_path / "a").metrics
    b = fly(scn, out_dir=tmp_path / "b").metrics
    assert a == b


@pytest.mark.parametrize("mode", ["attitude", "position"])
def test_two_processes_over_udp(tmp_path, mode):
    scn = Scenario(planner="qp", controller="mpc", mode=mode)
    res = fly(scn, out_dir=tmp_path, transport="udp")
    # the companion answers every period (take-off included), so the two-process flight is the
    # in-process one, metric for metric, bit for bit
    assert res.metrics == fly(scn, out_dir=tmp_path / "pipe").metrics
    m = res.metrics
    assert not m["crash"]
    assert m["min_clear"] >= res.scenario.clearance_m - 3.0, m
    assert m["rms_err"] < 0.7 * hold_rms(res), m
    # the companion's pace line: from its first message to done, all of the take-off and the mission
    pace = res.extra["pace"]
    assert pace["sim_s"] > 30.0 + res.scenario.distance_m / res.scenario.speed_mps - 25.0, pace
    assert pace["x_real_time"] == pytest.approx(pace["sim_s"] / pace["wall_s"])


@pytest.mark.parametrize("planner", [*REPLICAS, "qp"])
def test_position_mode_every_planner(tmp_path, planner):
    # The autopilot's own controller tracks the altitude target (climb rate shaped by the
    # flavor's WPNAV_SPEED_UP/DN), so a reactive reference is not better than holding altitude;
    # only the look-ahead plan starts the climb early enough to beat it.
    res = fly(Scenario(planner=planner, mode="position", **AIR), out_dir=tmp_path)
    check_common(res)
    if planner == "qp":
        assert res.metrics["min_clear"] >= res.scenario.clearance_m - 3.0, res.metrics
        assert res.metrics["rms_err"] < 0.7 * hold_rms(res), (res.metrics, hold_rms(res))


@pytest.mark.parametrize("mode", ["attitude", "position"])
def test_px4_flavor_flies_the_step(tmp_path, mode):
    res = fly(Scenario(flavor="px4", mode=mode, **AIR), out_dir=tmp_path)
    check_common(res)
    assert res.metrics["min_clear"] >= res.scenario.clearance_m - 3.0, res.metrics
    assert res.metrics["rms_err"] < 0.7 * hold_rms(res), (res.metrics, hold_rms(res))


@pytest.mark.parametrize("controller", ["pid", "lqi"])
def test_thesis_controllers_within_bounded_authority_never_touch_the_ground(tmp_path, controller):
    # the price of bounded authority for controllers without anti-windup: measured, not hidden
    res = fly(Scenario(planner="gaussian", controller=controller, noise="none", **AIR), out_dir=tmp_path)
    m = res.metrics
    assert res.status.startswith("done: holding") and not m["crash"], res.status
    assert m["distance_m"] > 0.95 * res.scenario.distance_m
    assert m["min_clear"] > res.scenario.clearance_m - 4 * STEP_M, m  # measured: 24.0 m (lqi), 35.0 m (pid)


def _flew_at_speed(res) -> None:
    """The mission distance, at the asked speed (the window's mean), without touching the ground."""
    m, scn = res.metrics, res.scenario
    assert m["distance_m"] >= 0.95 * scn.distance_m, m
    # after the acceleration from the engage point (tilt-limited, ~5 s to 10 m/s): cruising at speed
    vx = [r["vx"] for r in res.truth_rows if scn.distance_m / 2 <= r["x"] <= scn.distance_m]
    assert len(vx) > 100 and min(vx) >= 0.9 * scn.speed_mps and max(vx) <= 1.1 * scn.speed_mps
    assert float(np.mean(vx)) == pytest.approx(scn.speed_mps, rel=0.03)
    assert not m["crash"] and m["min_clear"] > 0.5 * scn.clearance_m, m


@pytest.mark.parametrize("mode", ["attitude", "position"])
def test_px4_real_input_rules_and_message_mix_with_logging_on(tmp_path, mode):
    # The PX4 flavor enforces PX4's position-controller input check and sends what real PX4 sends,
    # including messages outside pymavlink's dialect; the companion logs every message and still flies.
    res = fly(Scenario(flavor="px4", mode=mode, log_messages=True), out_dir=tmp_path)
    assert res.status.startswith("done: holding"), res.status
    _flew_at_speed(res)
    logged = {r["type"] for r in read_json_topic(res.companion_log, "/mavlink/in")}
    assert {"UNKNOWN_8", "UNKNOWN_380", "UNKNOWN_410", "UNKNOWN_411"} <= logged, sorted(logged)
    out = read_json_topic(res.companion_log, "/mavlink/out")
    masks = {r["fields"]["type_mask"] for r in out if r["type"] == "SET_POSITION_TARGET_LOCAL_NED"}
    assert masks == {0x09C0}  # x y z + vx vy vz + yaw: valid for PX4


def test_px4_flavor_refuses_the_old_z_vx_vz_mask(tmp_path, monkeypatch):
    # Real PX4 1.17 with 0x0DD3 (vx without vy): "invalid setpoints", the vehicle sat on the ground.
    from companion.link import encode

    monkeypatch.setattr(encode, "MASK_POS_VEL_YAW", 0x0DD3)
    scn = Scenario(flavor="px4", mode="position", log_messages=False)
    res = fly(scn, out_dir=tmp_path)
    assert not res.status.startswith("done"), res.status
    assert max(r["alt"] for r in res.truth_rows) < 0.1  # armed in OFFBOARD, never left the ground
    assert res.metrics["distance_m"] < 0.1

"""Stalls of the companion in flight: it must never fly away on stale data (in-process SITL + companion).

The companion is simply not run for ``stall_s`` while the SITL flies on (what a garbage-collection
pause, a blocked write or CPU starvation does); meanwhile the autopilot flies the last setpoint and
the reports queue in the link. On waking, the companion drains the queue, sees that its last answer is
``stall_s`` old (stale: more than 0.1 s), stops commanding attitude and asks the autopilot to hold (in
position mode: a position-hold target), and re-engages by itself after 0.5 s of fresh data. The
attitude target it left behind is bounded around hover (3 m/s^2 either way), so what the autopilot
flew during the stall cannot have built a dangerous vertical speed.

Before these changes the 1 s stall in attitude mode climbed at 126 m/s to 1266 m.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from companion.app import Companion
from companion.cli import config_from_args
from companion.link.memory import pipe_pair
from sitl import cli as sitl_cli
from sitl.sim import Simulator
from tools.fly import Scenario, companion_args, sim_timeout_s, sitl_args

pytestmark = pytest.mark.loopback

STALLS_S = [0.2, 0.5, 1.0, 2.0, 5.0]
STEP_M = 5.0  # the step terrain's face


def stalled_flight(tmp_path, mode: str, flavor: str, stall_s: float, stall_after_s: float = 2.0) -> dict:
    scn = Scenario(mode=mode, flavor=flavor, start="airborne", log_messages=False, distance_m=70.0)
    a, b = pipe_pair()
    args = sitl_cli.build_parser().parse_args(sitl_args(scn, "pipe", tmp_path / "truth.mcap", lockstep=False))
    sim = Simulator(sitl_cli.config_from_args(args), [a])
    if flavor == "px4":
        sim.autopilot.params["COM_OBL_RC_ACT"] = 5  # offboard loss -> hold (what the companion advises)
    cfg = config_from_args(companion_args(scn, "pipe", tmp_path / "c.mcap", lockstep=False))
    cfg = dataclasses.replace(cfg, log=dataclasses.replace(cfg.log, every_message=False))
    comp = Companion(cfg, b, log_path=tmp_path / "c.mcap", clock=lambda: sim.t)
    out = {"max_above_plan": -math.inf, "min_clear": math.inf, "max_vz": 0.0, "states": set()}
    stall = None
    try:
        while not comp.done and sim.t < sim_timeout_s(scn) + stall_s:
            sim.step_period()
            tr, h = sim.truth, sim.terrain_h
            if comp.engaged_t is None:
                comp.spin_once()
                continue
            out["min_clear"] = min(out["min_clear"], tr.alt - h)
            out["max_above_plan"] = max(out["max_above_plan"], tr.alt - (h + scn.clearance_m))
            out["max_vz"] = max(out["max_vz"], abs(tr.vz_up))
            if stall is None and sim.t >= comp.engaged_t + stall_after_s:
                stall = (sim.t, sim.t + stall_s)
            if stall is not None and stall[0] <= sim.t < stall[1]:
                continue  # the companion is stopped; the SITL flies on, its reports queue up
            comp.spin_once()
            out["states"].add(str(comp.state))
        out.update(status=comp.status, crashed=sim.crashed, flown=sim.truth.x - comp.mission.x0)
    finally:
        comp.close()
        sim.close()
    return out


@pytest.mark.parametrize("stall_s", STALLS_S)
@pytest.mark.parametrize("flavor", ["ardupilot", "px4"])
@pytest.mark.parametrize("mode", ["attitude", "position"])
def test_a_stall_never_flies_away(tmp_path, mode, flavor, stall_s):
    r = stalled_flight(tmp_path, mode, flavor, stall_s)
    print(f"{mode} {flavor} stall {stall_s} s: max above plan {r['max_above_plan']:.2f} m, "
          f"min clearance {r['min_clear']:.2f} m, max |vz| {r['max_vz']:.2f} m/s, {r['status']}")  # fmt: skip
    assert not r["crashed"] and r["min_clear"] > 40.0 - STEP_M - 3.0, r
    # the look-ahead climbs up to the 5 m step before the face; a stall adds at most a few metres
    assert r["max_above_plan"] < STEP_M + 5.0, r
    assert r["max_vz"] < 6.0, r
    assert "stale" in r["states"], r  # it noticed
    assert r["status"].startswith("done: holding"), r  # re-engaged by itself and finished the mission
    assert r["flown"] >= 70.0, r

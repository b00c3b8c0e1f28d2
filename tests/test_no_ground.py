"""No ground in reach (``[safety] no_ground_s``): every reading a no-return, the companion says so and, when
it makes no progress, hands the vehicle to the autopilot's own hold after the configured time.

Over ``slope_takeoff`` seeds 2 and 3 (a 30 % downhill from the take-off spot) from a hover at 40 m, the 45 deg
beam (70 m) meets the ground ~92 m away: no reading is a hit. Before this, ``envelope`` + ``mpc`` climbed
to 56.6 m on the free air of its own beam and stood there for the whole flight (162 s, 0.0 m flown) with
no event and no failsafe. A family whose ground is in reach (the uphill and shallow seeds of the same
family, and ``dunes``) must not trigger it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from companion.filter import SensorHealth
from companion.messages import Plan, VehicleState
from companion.safety import Safety, SafetyConfig
from companion.terrain import TerrainMap
from sitl.terrain import make_terrain
from tools.fly import Scenario, fly

MARGIN_S = 0.5  # s: the hand-over is judged on a 100 Hz cycle; the mode change a heartbeat later
FLOOR_TOL_M = 1.0  # m: the hover's altitude may wander this much (no ground to follow)


def _hover(terrain: str, seed: int, distance_m: float = 110.0) -> Scenario:
    return Scenario(
        terrain=terrain, seed=seed, start="hover", clearance_m=40.0, speed_mps=10.0, tilt_deg=45.0,
        distance_m=distance_m, log_messages=False, truth_rate_hz=50.0,
    )  # fmt: skip


def _fly(scn: Scenario, tmp_path, monkeypatch, no_ground_s: float | None = None):
    if no_ground_s is not None:  # the configured time, as a [safety] no_ground_s in the companion's TOML
        import tools.fly as F

        orig = F.companion_config

        def cfg(*a, **k):
            c = orig(*a, **k)
            return dataclasses.replace(c, safety=dataclasses.replace(c.safety, no_ground_s=no_ground_s))

        monkeypatch.setattr(F, "companion_config", cfg)
    r = fly(scn, tmp_path, companion_topics=("/events",))
    events = [(float(e.get("t", e.get("_t"))), str(e["text"])) for e in r.extra["topics"]["/events"]]
    return r, events


@pytest.mark.parametrize(("seed", "no_ground_s"), [(2, None), (3, 4.0)])
def test_a_downhill_out_of_the_beams_reach_is_said_and_handed_to_the_autopilots_hold_in_time(
    seed, no_ground_s, tmp_path, monkeypatch
):
    t = make_terrain("slope_takeoff", seed=seed)
    assert t.params["grade"] == pytest.approx(-0.3)  # the ground falls away out of reach
    r, events = _fly(_hover("slope_takeoff", seed), tmp_path, monkeypatch, no_ground_s)
    limit = SafetyConfig().no_ground_s if no_ground_s is None else no_ground_s
    eng = r.engage_t
    said = [(tt, x) for tt, x in events if x.startswith("no ground in reach")]
    assert said and "70 m beam" in said[0][1] and said[0][0] - eng <= 1.0 + MARGIN_S, events
    hand = [(tt, x) for tt, x in events if "-> no_ground" in x]
    assert len(hand) == 1, events
    t_hand, text = hand[0]
    assert limit <= t_hand - eng <= limit + MARGIN_S, (t_hand, eng)
    assert "70 m beam" in text and f"for {limit:.1f} s" in text and "0.0 m flown" in text, text
    asked = [tt for tt, x in events if x.startswith("failsafe: asking the autopilot for")]
    assert asked and 0.0 <= asked[0] - t_hand <= 0.1, events
    assert any(x.startswith("done: safety hold: no_ground") for _, x in events), events
    # the run is a failure, never "ok"; the vehicle stayed at its height: no climb, never below the floor
    assert r.failure is not None and r.metrics["distance_flown_m"] < 1.0
    assert "; not flown: no ground in reach of the 70 m beam" in r.status, r.status  # the final line's
    alts = np.array([row["alt"] for row in r.truth_rows if row["t"] >= eng])
    clear = np.array([row["clearance"] for row in r.truth_rows if row["t"] >= eng])
    assert alts.max() <= 40.0 + FLOOR_TOL_M, alts.max()  # was 56.6 m: a floor over its own beam's free air
    assert clear.min() >= r.metrics["floor_m"] and not r.metrics["below_floor"]
    assert r.sim_s <= limit + 3.0  # the flight ended with the hold (was 162 s)


@pytest.mark.parametrize(("terrain", "seed"), [("slope_takeoff", 0), ("slope_takeoff", 1), ("dunes", 5)])
def test_ground_in_reach_never_triggers_it(terrain, seed, tmp_path, monkeypatch):
    # 4 s: shorter than the default, so a flight that saw no hit for that long would say so
    r, events = _fly(_hover(terrain, seed, distance_m=40.0), tmp_path, monkeypatch, no_ground_s=4.0)
    assert not [x for _, x in events if "no ground" in x or "no_ground" in x], events
    # flew the distance (how fast is not this test's: at 40 m over a 30 % uphill from rest it is "slow")
    assert r.metrics["completed"] and not r.metrics["ground_contact"] and not r.metrics["below_floor"]


# --- the monitor alone -------------------------------------------------------------------------------
GOOD = SensorHealth(healthy=True, last_good_t=0.0, state="healthy", reason="ok")
LOST = SensorHealth(healthy=False, last_good_t=0.0, state="unhealthy", reason="no good reading for 1.01 s")


def _plan(t, alt=40.0):
    return Plan(t=t, alt_ref=alt, climb_ref=0.0, speed_ref=10.0, s=np.zeros(0), alt=np.zeros(0), planner="x")


def _run(s: Safety, m: TerrainMap, speed: float, until: float, health=None, hit_at=None, dt=0.01):
    """Cycles at ``dt`` flying ``speed`` from x = 0; ``hit_at`` (t): one hit 30 m ahead then."""
    out = []
    for k in range(int(round(until / dt)) + 1):
        t = k * dt
        if hit_at is not None and abs(t - hit_at) < dt / 2:
            m.add_hit(t * speed + 30.0, -20.0)
        h = health or SensorHealth(healthy=True, last_good_t=t, state="healthy", reason="ok")
        st = VehicleState(t=t, x=t * speed, alt=40.0, vx=speed, vz_up=0.0)
        out.append((t, s.check(t, st, _plan(t), h, m)))
    return out


def _first(out, state):
    return next((t for t, d in out if d.state == state), None)


@pytest.mark.parametrize("limit", [2.0, 5.0, 10.0])
def test_standing_still_with_no_hit_hands_over_at_the_configured_time(limit):
    m = TerrainMap()
    m.follow(0.0)
    s = Safety(SafetyConfig(no_ground_s=limit), 40.0, np.radians(45), 70.0, speed_mps=10.0)
    out = _run(s, m, 0.0, limit + 1.0)
    t = _first(out, "no_ground")
    assert t == pytest.approx(limit, abs=0.011)
    d = dict(out)[t]
    assert d.action == "hold" and d.speed_scale == 0.0 and d.plan.alt_ref == 40.0 and d.plan.climb_ref == 0.0
    said = [(tt, e) for tt, dd in out for e in dd.events if e.startswith("no ground in reach")]
    assert len(said) == 1 and said[0][0] == pytest.approx(1.0, abs=0.011)  # sensor_timeout_s
    assert all(dd.state == "no_ground" for tt, dd in out if tt >= t)  # handed over: it stays so


def test_progress_a_hit_a_lost_sensor_or_disabled_never_hand_over():
    rng = np.random.default_rng(7)
    for _ in range(5):
        limit = float(rng.uniform(2.0, 6.0))

        def new(limit=limit):
            m = TerrainMap()
            m.follow(0.0)
            return Safety(SafetyConfig(no_ground_s=limit), 40.0, np.radians(45), 70.0, speed_mps=10.0), m

        s, m = new()  # flying at least half the asked speed: blind, but on its way (a planner that flies on)
        assert _first(_run(s, m, float(rng.uniform(5.0, 10.0)), limit + 1.0), "no_ground") is None
        s, m = new()  # a hit before the time is up restarts the window
        hit = float(rng.uniform(0.5, limit - 0.2))
        assert _first(_run(s, m, 0.0, hit + limit - 0.1, hit_at=hit), "no_ground") is None
        s, m = new()  # a lost sensor is the terrain failsafe's, not this
        out = _run(s, m, 0.0, limit + 1.0, health=LOST)
        assert _first(out, "no_ground") is None and _first(out, "sensor_lost") is not None
        s = Safety(SafetyConfig(no_ground_s=0.0), 40.0, np.radians(45), 70.0, speed_mps=10.0)  # disabled
        m = TerrainMap()
        m.follow(0.0)
        out = _run(s, m, 0.0, limit + 1.0)
        assert _first(out, "no_ground") is None and not any(d.events for _, d in out)


def test_the_companion_process_exits_1_with_it_in_its_final_line(tmp_path, monkeypatch):
    import subprocess

    import tools.fly as F

    procs = []

    class Recorded(subprocess.Popen):
        def __init__(self, cmd, *a, **k):
            super().__init__(cmd, *a, **k)
            procs.append((cmd, self))

    monkeypatch.setattr(F.subprocess, "Popen", Recorded)
    scn = dataclasses.replace(_hover("slope_takeoff", 2), distance_m=110.0)
    r = fly(scn, tmp_path, transport="udp")  # ``companion run`` and ``sitl`` as processes, lockstep
    comp = [p for cmd, p in procs if "companion" in cmd]
    assert len(comp) == 1 and comp[0].returncode == 1  # a failure (the other failsafe ends exit 0)
    assert "; not flown: no ground in reach of the 70 m beam for 10.0 s" in r.status, r.status
    assert "0.0 m flown: hold; left: holding in" in r.status, r.status

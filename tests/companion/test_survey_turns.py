"""After a route's corner the companion gets back to the asked speed within what the beam's geometry and the
airframe allow (issue 19, the creep): two 20 m lines 6 m apart over the rough hillside (seeded), 10 m above
the ground, 7 m/s, the 7 m/s crosswind, position output, from the SITL's start in the air
(tools.survey_flight, in-process, realistic quad, full physics). Today's code before the fix crept at
0.1-0.2 m/s over the second line's first metres for 20 s and more (docs/missions.md).

The bounds, from the geometry and the airframe (none fitted to the flight):

* ``N`` m: after a 90 deg turn the 45 deg beam has hit nothing of the new line within ``h tan(tilt)`` of the
  corner (its footprint), then the vehicle needs the run-up to 95 % of the asked speed at the planner's
  acceleration ``a = min(0.8 g tan(max_tilt), max_accel)``: ``N = h tan(tilt) + (0.95 v)^2 / 2a``.
* ``T`` s from leaving the line's first metre: the worst climb the guarantee asks over that stretch (ground
  bounded only by the beam's free space from the corner: within ``min_clearance`` of the vehicle's own height
  just ahead, plus the planner's ``alt_margin`` and ``pos_margin`` along the 45 deg beam) at the climb limits,
  the run-up, and the rest of ``N`` at 95 % of the speed.
"""

from __future__ import annotations

import functools
import math

import pytest

from companion.config import MIN_CLEARANCE_FRACTION
from companion.control.base import VehicleParams
from companion.planner.envelope import EnvelopePlanner
from tools.survey_flight import REACH_FRACTION, fly_companion, pattern_for

pytestmark = pytest.mark.loopback

HEIGHT_M, SPEED_MPS, TILT_DEG = 10.0, 7.0, 45.0
G = 9.8


def bounds() -> tuple[float, float]:
    v = VehicleParams.load("realistic")
    p = EnvelopePlanner()  # its defaults: the margins the flights plan with
    a = min(0.8 * G * math.tan(v.max_pitch_rad), v.max_accel_mps2)  # the planner's speed-up (accel_frac 0.8)
    v95 = REACH_FRACTION * SPEED_MPS
    run_up = v95 * v95 / (2 * a)
    n = HEIGHT_M * math.tan(math.radians(TILT_DEG)) + run_up
    climb = MIN_CLEARANCE_FRACTION * HEIGHT_M + p.alt_margin + p.pos_margin / math.tan(math.radians(TILT_DEG))
    vc, ac = v.max_climb_mps, v.max_vert_accel_mps2
    ramp = vc * vc / (2 * ac)  # m climbed reaching the climb limit
    t_climb = vc / ac + (climb - ramp) / vc if climb > ramp else math.sqrt(2 * climb / ac)
    return n, t_climb + v95 / a + max(n - run_up - 1.0, 0.0) / v95


@functools.cache
def flight(seed: int, wind: str):
    return fly_companion(
        pattern_for(2, 6.0, 20.0, HEIGHT_M, SPEED_MPS), mode="position", wind=wind, seed=seed,
        airborne=True, max_s=60.0,
    )  # fmt: skip


def test_the_bounds_from_the_geometry_and_the_airframe():
    n, t = bounds()
    # 10 m unseen + 5.53 m run-up at 4 m/s^2; 1.5 s climbing 4 m, 1.66 s run-up, 1.35 s at 6.65 m/s
    assert n == pytest.approx(15.53, abs=0.01)
    assert t == pytest.approx(4.51, abs=0.02)


@pytest.mark.parametrize("seed", [1, 2])
def test_after_the_turn_the_vehicle_is_at_the_asked_speed_within_the_beams_reach_and_run_up(seed):
    f = flight(seed, "7@270")
    m = f.metrics
    assert f.complete and not f.crashed and m["complete"], (f.status, m["failed"])
    assert not m["total"]["ground_contact"] and m["total"]["lowest_clearance_m"] > 0.8 * HEIGHT_M
    n, t = bounds()
    after = m["lines"][1]  # the line after the corners
    assert after["reach_m"] is not None, after
    # measured (seed 1): 5.7 m, 0.85 s after leaving the first metre; before the fix the vehicle crept
    # over the first metres (0.1-0.2 m/s) and the flight took 74.7 s instead of 16.7 s
    assert after["reach_m"] <= n and after["reach_s"] <= t, (after, n, t)
    assert m["total"]["cross_track_rms_m"] <= 0.5  # the bar in wind
    # the companion's own verdict judges the route by its legs (companion.verdict): each 20 m line at the
    # asked speed up to its corner's slow-down, the route within its legs' ideal time / 90 % (seed 1:
    # 16.65 s of 19.44 s / 90 %); the single-line rules said "slow: cruised 3.31 m/s of the asked 7 m/s"
    assert m["companion_verdict"] == "flown as asked", m["companion_verdict"]

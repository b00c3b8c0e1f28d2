"""After a route's corner the companion, with attitude output, gets going on the next line within what the
beam's geometry and the airframe allow (issue 19, the creep): two 20 m lines 6 m apart over the rough
hillside (seeded), 10 m above the ground, 7 m/s, the 7 m/s crosswind, from the SITL's start in the air
(tools.survey_flight, in-process, realistic quad, full physics), as ``test_survey_turns.py`` flies it with
position output. Attitude output turns at the corner (an attitude target's pitch and roll are about its yaw):
before the sweep (companion.mission TURN_SWEEP_RAD) it crept at 0.1-0.3 m/s over the second line's first
metres for 20 s (57.9-58.1 s for the flight, docs/missions.md).

The bounds are ``test_survey_turns.bounds()`` (none fitted to the flight): ``N`` the beam's footprint
``h tan(tilt)`` (nothing of the new line hit before it) plus the run-up to 95 % of the asked speed, ``T`` the
worst climb the guarantee asks over that stretch, the run-up, and the rest of ``N`` at 95 % of the speed.
The line after the corner must be *past* ``N`` within ``T`` of leaving its first metre. (It does not fly 95 %
of the asked speed on this line in attitude output: there the envelope planner's wall -- the beam's
footprint, 7.4-9.5 m ahead -- holds it at 5.2-5.5 m/s, before the sweep as after; see docs/missions.md.)
"""

from __future__ import annotations

import functools
import math

import pytest

from tests.companion.test_survey_turns import HEIGHT_M, SPEED_MPS, bounds
from tools.survey_flight import fly_companion, pattern_for

pytestmark = pytest.mark.loopback


@functools.cache
def flight(seed: int):
    pattern = pattern_for(2, 6.0, 20.0, HEIGHT_M, SPEED_MPS)
    f = fly_companion(pattern, mode="attitude", wind="7@270", seed=seed, airborne=True, max_s=60.0)
    return pattern, f


def past(samples, line, s_to: float):
    """(t of the last sample in the line's first metre before it first gets ``s_to`` along, that t), or
    None."""
    (ax, ay), (bx, by) = line
    length = math.hypot(bx - ax, by - ay)
    ux, uy = (bx - ax) / length, (by - ay) / length
    left = None
    for t, x, y, _c in samples:
        s = (x - ax) * ux + (y - ay) * uy
        if abs(-(x - ax) * uy + (y - ay) * ux) > 3.0 or s < -1.0:
            continue
        if s < 1.0:
            left = t
        elif s >= s_to and left is not None:
            return left, t
    return None


def test_after_the_corner_the_vehicle_is_past_the_beams_reach_and_run_up_in_time():
    pattern, f = flight(1)
    m = f.metrics
    assert f.complete and not f.crashed and m["complete"], (f.status, m["failed"])
    assert not m["total"]["ground_contact"] and m["total"]["lowest_clearance_m"] > 0.8 * HEIGHT_M
    n, t = bounds()
    got = past(f.samples, pattern.lines[1], n)
    assert got is not None
    left, at = got
    # measured: 2.96 s after leaving the first metre (T 4.52 s); the code before the sweep: 36.09 s
    assert at - left <= t, (at - left, n, t)
    after = m["lines"][1]
    # no climb bought it: the line flies no higher over the asked height than before the sweep (-0.30..+0.24
    # m then; now -0.36..-0.14 m), and the cross-track within the bar in wind (0.205 m rms)
    assert after["clearance_err_max_m"] <= 0.24, after
    assert m["total"]["cross_track_rms_m"] <= 0.5
    assert m["total"]["time_s"] < 30.0  # 21.15 s; before the sweep 58.1 s


def _mission():
    from companion.config import load_config
    from companion.mission import Mission

    ctl = {"name": "mpc", "mode": "attitude"}
    return Mission(
        load_config(None, {"mission": {"clearance_m": HEIGHT_M, "tilt_deg": 45.0}, "controller": ctl})
    )


@pytest.mark.parametrize("seed", range(12))
def test_the_sweep_looks_at_the_next_leg_at_the_beams_reach(seed):
    """Seeded random corners: a leg shorter than the beam's reach ``h tan(tilt)`` (10 m) is swept toward the
    point of the leg after it at that reach from its start (checked from the geometry: on that leg's line,
    past its start, at the reach); a longer leg and the last one are not."""
    import random

    from companion.track import TrackFrame

    rng = random.Random(seed)
    reach = HEIGHT_M * math.tan(math.radians(45.0))
    h = rng.uniform(-math.pi, math.pi)
    length = rng.uniform(1.0, 0.95 * reach)
    turn = rng.choice((-1.0, 1.0)) * rng.uniform(math.radians(30.0), math.radians(150.0))
    s0 = (rng.uniform(-50, 50), rng.uniform(-50, 50))
    e = (s0[0] + length * math.cos(h), s0[1] + length * math.sin(h))
    f = (e[0] + 20.0 * math.cos(h + turn), e[1] + 20.0 * math.sin(h + turn))
    legs = [(TrackFrame.leg(s0, e), length, 1), (TrackFrame.leg(e, f), 20.0, 2)]
    m = _mission()
    m.legs, m.leg_i = legs, 0
    sweep = m._sweep()
    assert sweep is not None
    p = (s0[0] + reach * math.cos(h + sweep), s0[1] + reach * math.sin(h + sweep))
    along, cross = legs[1][0].point_to_track(*p)
    assert abs(cross) < 1e-6 and 0.0 <= along <= 20.0, (along, cross)
    m.leg_i = 1  # the last leg: nothing after it to sweep
    assert m._sweep() is None
    m.legs, m.leg_i = [(legs[0][0], reach + 0.5, 1), legs[1]], 0  # its end at or past the beam's footprint
    assert m._sweep() is None

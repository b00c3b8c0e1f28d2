import numpy as np
import pytest

from companion.messages import VehicleState
from companion.planner import PLANNERS, PlannerContext
from companion.terrain import TerrainMap

CTX = PlannerContext(
    clearance_m=40.0, max_climb_mps=5.0, max_descent_mps=3.0, max_vert_accel_mps2=5.0, min_clearance_m=10.0
)


def _map(h, s1: float, s0: float = 0.0) -> TerrainMap:
    m = TerrainMap()
    for s in np.arange(s0, s1 + 1e-9, 0.1):
        m.add_hit(float(s), h(float(s)))
    return m


def _state(x=10.0, alt=40.0, vz=0.0, t=0.0):
    return VehicleState(t=t, x=x, alt=alt, vx=10.0, vz_up=vz)


def _check_limits(p, plan):
    v = np.diff(plan.alt) / p.dt
    assert v.max() <= CTX.max_climb_mps + 1e-3
    assert v.min() >= -CTX.max_descent_mps - 1e-3
    acc = np.diff(v) / p.dt
    assert acc.max() <= CTX.max_vert_accel_mps2 + 1e-2 and acc.min() >= -CTX.max_vert_accel_mps2 - 1e-2


def test_flat_terrain_holds_the_clearance():
    p = PLANNERS.create("qp", ctx=CTX)
    plan = p.plan(0.0, _state(), _map(lambda s: 0.0, 100.0))
    assert plan.alt_ref == pytest.approx(40.0, abs=1e-3)
    np.testing.assert_allclose(plan.alt, 40.0, atol=1e-3)
    assert plan.s[0] == 10.0 and plan.s[1] == pytest.approx(10.0 + 10.0 * p.dt)


def test_climbs_before_a_5m_step_within_limits_and_above_the_floor():
    step = 40.0
    h = lambda s: 5.0 if s >= step else 0.0  # noqa: E731
    m = _map(h, 100.0)
    p = PLANNERS.create("qp", ctx=CTX, init="state")
    plan = p.plan(0.0, _state(x=20.0), m)
    before = plan.s < step - 1.0
    assert plan.alt[before].max() > 41.0  # started climbing well before the step
    terrain = np.array([h(s) for s in plan.s])
    assert np.all(plan.alt[1:] - terrain[1:] >= CTX.min_clearance_m - 1e-3)
    _check_limits(p, plan)
    assert plan.alt[plan.s > step + 15].min() == pytest.approx(45.0, abs=0.3)


def test_hard_min_clearance_on_a_late_seen_wall_climbs_at_the_limit():
    # wall 32 m high 15 m ahead: the floor (42 m) is reachable only by climbing hard
    h = lambda s: 32.0 if s >= 25.0 else 0.0  # noqa: E731
    p = PLANNERS.create("qp", ctx=CTX, init="state")
    plan = p.plan(0.0, _state(x=10.0), _map(h, 60.0))
    terrain = np.array([h(s) for s in plan.s])
    ok = plan.s >= 25.0
    assert np.all(plan.alt[ok] - terrain[ok] >= CTX.min_clearance_m - 1e-3)
    _check_limits(p, plan)


def test_unknown_cells_never_lead_to_a_planned_descent():
    # known flat ground to 20 m, nothing beyond; the vehicle is 5 m too high
    p = PLANNERS.create("qp", ctx=CTX, init="state")
    plan = p.plan(0.0, _state(x=10.0, alt=45.0), _map(lambda s: 0.0, 20.0))
    unknown = plan.s > 20.5
    assert unknown.sum() > 10
    v = np.diff(plan.alt) / p.dt
    assert np.all(v[unknown[1:]] >= -1e-3)
    assert plan.alt[unknown].min() >= plan.alt[~unknown][-1] - 1e-3
    # nothing known at all: hold
    p.reset()
    plan = p.plan(0.0, _state(x=10.0, alt=45.0), TerrainMap())
    assert np.all(np.diff(plan.alt) >= -1e-3)
    assert plan.alt_ref == pytest.approx(45.0, abs=1e-3)


def test_consecutive_plans_continue_the_previous_one():
    h = lambda s: 5.0 if s >= 40.0 else 0.0  # noqa: E731
    m = _map(h, 100.0)
    p = PLANNERS.create("qp", ctx=CTX, replan_s=0.0)  # a solve every cycle
    a = p.plan(0.0, _state(x=20.0), m)
    b = p.plan(0.01, _state(x=20.1, t=0.01), m)
    assert b.alt[0] == pytest.approx(a.alt_ref, abs=1e-6)  # started from the previous plan at t + dt
    c = p.plan(0.02, _state(x=20.2, t=0.02, alt=30.0), m)  # drifted 10 m: re-anchored on the vehicle
    assert c.alt[0] == 30.0 and p.anchor.reanchored == 1


def test_between_solves_the_last_plan_is_flown_on():
    h = lambda s: 5.0 if s >= 40.0 else 0.0  # noqa: E731
    m = _map(h, 100.0)
    p = PLANNERS.create("qp", ctx=CTX)  # replan_s 0.05: a solve every 5th cycle at 100 Hz
    every = PLANNERS.create("qp", ctx=CTX, replan_s=0.0)
    plans = [p.plan(0.01 * k, _state(x=20.0 + 0.1 * k, t=0.01 * k), m) for k in range(10)]
    assert p.solves == 2  # t = 0 and t = 0.05
    first = every.plan(0.0, _state(x=20.0), m)
    assert plans[0].alt_ref == first.alt_ref and np.array_equal(plans[0].alt, first.alt)  # same solve
    for k in range(1, 5):  # in between: the solved trajectory one control step ahead, the same profile
        alt, climb, _ = every.anchor.at(0.01 * k + p.lead_s)
        assert plans[k].alt_ref == pytest.approx(alt, abs=1e-12)
        assert plans[k].climb_ref == pytest.approx(climb, abs=1e-12)
        assert plans[k].s is plans[0].s and plans[k].t == pytest.approx(0.01 * k)
    assert plans[5].s[0] == pytest.approx(20.5)  # solved again from where the vehicle is
    # a vehicle that drifted off the plan gets a new one at once, not at the next solve time
    p.plan(0.06, _state(x=20.6, t=0.06, alt=30.0), m)
    assert p.solves == 3 and p.anchor.reanchored == 1


def test_replan_period_must_not_be_negative():
    with pytest.raises(ValueError, match="replan_s"):
        PLANNERS.create("qp", ctx=CTX, replan_s=-0.01)


def _floor_by_definition(d_known, up_k, behind_up):
    """Unknown knot floor = max(upper of the nearest known knot before (else behind), after)."""
    out = []
    for i, k in enumerate(d_known):
        if k:
            out.append(up_k[i])
            continue
        before = [up_k[j] for j in range(i) if d_known[j]]
        after = [up_k[j] for j in range(i + 1, len(d_known)) if d_known[j]]
        out.append(max(before[-1] if before else behind_up, after[0] if after else -np.inf))
    return np.array(out)


@pytest.mark.parametrize("pattern", ["all", "prefix", "holes", "none"])
def test_knot_floor_follows_its_definition_for_every_known_pattern(pattern):
    ctx = PlannerContext(clearance_m=40.0, min_clearance_m=10.0)
    qp = PLANNERS.create("qp", ctx=ctx)
    rng = np.random.default_rng(1)
    m = TerrainMap()
    for i in range(-20, 700):
        s = 10.0 + 0.1 * i
        # "none": no knot known, but the beam sees ahead (its newest hits are past the knots' span)
        seen = {"all": True, "prefix": s < 40.0, "holes": (s % 9.0) < 5.0, "none": s < 9.5 or s > 75.0}[
            pattern
        ]
        if seen:
            m.add_hit(s, rng.uniform(0.0, 6.0))
    d_k, floor_k, known_k = qp.knot_terrain(10.0, 10.0, m)
    ds = 1.5  # 10 m/s * 0.15 s per knot
    w = m.window_cells(100, 100 + int(np.ceil((qp.n + 0.5) * ds / 0.1)) + 1)  # what the planner reads
    edges = 10.0 + ds * (np.arange(qp.n) + 0.5)
    edges[0] = 10.0
    ends = np.append(edges[1:], np.inf)
    up_k, mean_k = [], []
    for e0, e1 in zip(edges, ends, strict=True):
        sel = w.known & (w.s >= e0 - 1e-9) & (w.s < e1 - 1e-9)
        up_k.append(w.upper[sel].max() if sel.any() else -np.inf)
        mean_k.append(w.h[sel].mean() if sel.any() else np.nan)
    want_known = np.isfinite(mean_k)
    np.testing.assert_array_equal(known_k, want_known)
    np.testing.assert_allclose(d_k[known_k], np.array(mean_k)[known_k] + 40.0, rtol=1e-12)
    behind = m.window(8.0, 10.0)
    behind_up = behind.upper[behind.known].max() if behind.known.any() else -np.inf
    np.testing.assert_array_equal(floor_k, _floor_by_definition(want_known, up_k, behind_up) + 10.0)
    assert {"all": known_k.all(), "prefix": 0 < known_k.sum() < qp.n, "holes": True, "none": True}[pattern]


DOWN_CTX = PlannerContext(
    clearance_m=10.0, speed_mps=5.0, max_climb_mps=2.5, max_descent_mps=1.5, max_vert_accel_mps2=5.0,
    min_clearance_m=2.5,
)  # fmt: skip


def test_over_ground_seen_behind_by_a_downward_beam_the_plan_descends_to_it_within_limits_and_floor():
    # ground falling 0.25 m/m seen from 0 to 20 m, the vehicle at 23 m (its beam lands behind it) and 4 m too
    # high over the newest seen ground (-5 m); every cell ahead is unknown
    m = TerrainMap()
    m.follow(23.0)
    for i in range(0, 201):
        m.add_hit(0.1 * i, -0.25 * 0.1 * i)
    p = PLANNERS.create("qp", ctx=DOWN_CTX, init="state")
    plan = p.plan(0.0, VehicleState(t=0.0, x=23.0, alt=9.0, vx=5.0, vz_up=0.0), m)
    v = np.diff(plan.alt) / p.dt
    assert plan.alt[-1] < 9.0 - 3.0  # it descends (the old rule: never, into unknown cells)
    assert plan.alt[-1] > -5.0 + 10.0 - 0.5  # toward the newest ground + the clearance, not past it
    assert v.min() >= -DOWN_CTX.max_descent_mps - 1e-3  # within the descent limit
    assert plan.alt.min() >= -0.25 * 18.0 + 2.5 - 1e-3  # the floor: highest ground seen recently + min
    assert p.last_seen is not None and p.last_seen.behind_m == pytest.approx(3.0)

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

from companion.messages import VehicleState
from companion.planner import PLANNERS, PlannerContext
from companion.planner.cubic import matlab_round
from companion.terrain import TerrainMap


def _flat_then(step_at_m: float, h: float) -> TerrainMap:
    m = TerrainMap()
    for i in range(0, 200):
        s = i * 0.1
        m.add_hit(s, h if s >= step_at_m - 1e-9 else 0.0)
    return m


def test_matlab_round_halves_away_from_zero():
    assert matlab_round(37.5) == 38 and matlab_round(2.5) == 3 and matlab_round(-2.5) == -3


def test_command_is_pchip_through_the_four_knots_2m_ahead():
    ctx = PlannerContext(clearance_m=40.0)
    m = _flat_then(13.0, 5.0)  # vehicle at x = 10: knots 12.5 (h 0), 13.8 (5), 15.0 (5)
    p = PLANNERS.create("cubic", ctx=ctx)
    plan = p.plan(0.0, VehicleState(t=0.0, x=10.0, alt=40.0, vx=10.0, vz_up=0.0), m)
    ref = PchipInterpolator([10.0, 12.5, 13.8, 15.0], [40.0, 40.0, 45.0, 45.0])
    assert plan.alt_ref == pytest.approx(float(ref(12.0)), abs=1e-9)
    np.testing.assert_allclose(plan.s, [10, 11, 12, 13, 14, 15])
    np.testing.assert_allclose(plan.alt, ref(plan.s), atol=1e-9)
    # pchip is shape preserving: no overshoot above the 45 m knots, no dip below 40
    assert plan.alt.max() <= 45.0 + 1e-9 and plan.alt.min() >= 40.0 - 1e-9


def test_knot_values_use_d_and_the_current_altitude():
    ctx = PlannerContext(clearance_m=30.0)
    m = TerrainMap()
    for i in range(100, 151):
        m.add_hit(i * 0.1, 2.0)
    p = PLANNERS.create("cubic", ctx=ctx)
    plan = p.plan(0.0, VehicleState(t=0.0, x=10.0, alt=35.0, vx=10.0, vz_up=0.0), m)
    ref = PchipInterpolator([10.0, 12.5, 13.8, 15.0], [35.0, 32.0, 32.0, 32.0])
    assert plan.alt_ref == pytest.approx(float(ref(12.0)))


@pytest.mark.parametrize("seed", range(6))
def test_pchip_is_scipys_pchip_bit_for_bit(seed):
    """Our plain-Python pchip (no scipy object per cycle) against scipy, including flats, sign
    changes, extrapolation both sides and points exactly on the knots."""
    from companion.planner.cubic import pchip

    rng = np.random.default_rng(seed)
    for n in (2, 3, 4, 6):
        xk = np.cumsum(rng.uniform(0.05, 3.0, n)) + rng.uniform(-50.0, 50.0)
        yk = rng.choice([0.0, 5.0, -3.0, 40.0], n) + (rng.normal(0.0, 2.0, n) if seed % 2 else 0.0)
        xs = np.concatenate([rng.uniform(xk[0] - 3.0, xk[-1] + 3.0, 40), xk])
        want = PchipInterpolator(xk, yk, extrapolate=True)(xs)
        np.testing.assert_array_equal(np.array(pchip(xk, yk, xs)), want)
    with pytest.raises(ValueError, match="strictly increasing"):
        pchip([0.0, 1.0, 1.0], [0.0, 1.0, 2.0], [0.5])

import math

import numpy as np
import pytest

from companion.messages import VehicleState
from companion.planner import PLANNERS, PlannerContext
from companion.terrain import TerrainMap


def _map(heights: dict[int, float]) -> TerrainMap:
    m = TerrainMap()
    for i, h in heights.items():
        m.add_hit(i * 0.1, h)
    return m


def _weights(sigma: float) -> np.ndarray:
    # fspecial('gaussian', [1 22], sigma), first 11 taps, renormalised -- from the formula directly
    taps = [math.exp(-((j - 10.5) ** 2) / (2 * sigma**2)) for j in range(22)]
    first = np.array(taps[:11])
    return first / first.sum()


@pytest.mark.parametrize(
    ("alt", "sigma"), [(40.0, 25.0), (42.0, 25.0), (43.0, 25.0), (44.0, 5.0), (39.0, 25.0)]
)
def test_weighted_mean_of_the_11_cells_ahead_with_the_b1_sigma_rule(alt, sigma):
    ctx = PlannerContext(clearance_m=40.0)
    heights = {100 + j: 0.5 * j for j in range(11)}  # 0 .. 5 m over the 11 cells ahead
    heights.update({99: 50.0, 111: 50.0})  # outside the 11 cells: must not count
    p = PLANNERS.create("gaussian", ctx=ctx)
    plan = p.plan(0.0, VehicleState(t=0.0, x=10.0, alt=alt, vx=10.0, vz_up=0.0), _map(heights))
    d = np.array([0.5 * j + 40.0 for j in range(11)])
    assert plan.alt_ref == pytest.approx(float(d @ _weights(sigma)), abs=1e-9)
    assert plan.planner == "gaussian"


def test_weights_grow_toward_the_far_cell_as_the_b1_code_does():
    w = _weights(5.0)
    assert np.all(np.diff(w) > 0)
    ctx = PlannerContext(clearance_m=40.0)
    m = _map({100 + j: (5.0 if j == 10 else 0.0) for j in range(11)})
    near = _map({100 + j: (5.0 if j == 0 else 0.0) for j in range(11)})
    p = PLANNERS.create("gaussian", ctx=ctx)
    st = VehicleState(t=0.0, x=10.0, alt=44.0, vx=10.0, vz_up=0.0)  # sigma 5
    assert p.plan(0.0, st, m).alt_ref - 40 == pytest.approx(5 * w[-1])
    assert p.plan(0.0, st, near).alt_ref - 40 == pytest.approx(5 * w[0])
    assert w[-1] / w[0] == pytest.approx(math.exp((10.5**2 - 0.5**2) / (2 * 5.0**2)))


def test_unknown_cells_take_the_nearest_known_behind_and_empty_holds_altitude():
    ctx = PlannerContext(clearance_m=40.0)
    p = PLANNERS.create("gaussian", ctx=ctx)
    st = VehicleState(t=0.0, x=10.0, alt=41.0, vx=10.0, vz_up=0.0)
    m = _map({100: 1.0, 101: 2.0})  # cells 102..110 unknown -> 2.0
    w = _weights(25.0)
    expect = 41.0 * w[0] + 42.0 * w[1:].sum()
    assert p.plan(0.0, st, m).alt_ref == pytest.approx(expect)
    assert p.plan(0.0, st, TerrainMap()).alt_ref == 41.0

import pytest

from companion.messages import VehicleState
from companion.planner import PLANNERS, PlannerContext
from companion.terrain import TerrainMap


@pytest.mark.parametrize(("alt", "h5"), [(40.0, 5.0), (45.0, 0.0), (41.3, 2.2)])
def test_value_two_metres_along_the_line_to_d_five_metres_ahead(alt, h5):
    m = TerrainMap()
    m.add_hit(15.0, h5)
    m.add_hit(12.0, 99.0)  # in between: a linear spline ignores it
    p = PLANNERS.create("linear", ctx=PlannerContext(clearance_m=40.0))
    plan = p.plan(0.0, VehicleState(t=0.0, x=10.0, alt=alt, vx=10.0, vz_up=0.0), m)
    d5 = h5 + 40.0
    assert plan.alt_ref == pytest.approx(alt + (d5 - alt) * 2 / 5)
    assert plan.alt[-1] == pytest.approx(d5)


def test_unknown_far_knot_falls_back_to_nearest_known_behind():
    m = TerrainMap()
    m.add_hit(12.0, 3.0)
    p = PLANNERS.create("linear", ctx=PlannerContext(clearance_m=40.0))
    plan = p.plan(0.0, VehicleState(t=0.0, x=10.0, alt=40.0, vx=10.0, vz_up=0.0), m)
    assert plan.alt_ref == pytest.approx(40.0 + 3.0 * 2 / 5)

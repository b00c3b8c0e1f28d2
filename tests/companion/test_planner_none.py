import pytest

from companion.messages import VehicleState
from companion.planner import PLANNERS, PlannerContext
from companion.terrain import TerrainMap


def test_follows_d_at_the_vehicle_cell_only():
    m = TerrainMap()
    m.add_hit(10.0, 2.5)
    m.add_hit(10.5, 9.0)  # ahead: ignored by the reactive method
    p = PLANNERS.create("none", ctx=PlannerContext(clearance_m=40.0))
    plan = p.plan(0.0, VehicleState(t=0.0, x=10.0, alt=44.0, vx=10.0, vz_up=0.0), m)
    assert plan.alt_ref == pytest.approx(42.5)


def test_unseen_vehicle_cell_uses_last_cell_behind_then_holds():
    p = PLANNERS.create("none", ctx=PlannerContext(clearance_m=40.0))
    m = TerrainMap()
    m.add_hit(9.8, 1.0)
    st = VehicleState(t=0.0, x=10.0, alt=44.0, vx=10.0, vz_up=0.0)
    assert p.plan(0.0, st, m).alt_ref == pytest.approx(41.0)
    assert p.plan(0.01, VehicleState(t=0.01, x=30.0, alt=44.0, vx=10.0, vz_up=0.0), m).alt_ref == 41.0
    p.reset()
    assert p.plan(0.0, st, TerrainMap()).alt_ref == 44.0


def test_importing_the_package_registers_every_planner():
    assert set(PLANNERS.names()) >= {"gaussian", "cubic", "linear", "mpc_path", "none", "qp"}

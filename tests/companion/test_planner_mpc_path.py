import numpy as np
import pytest

from companion.messages import VehicleState
from companion.planner import PLANNERS, PlannerContext
from companion.terrain import TerrainMap

CTX = PlannerContext(clearance_m=40.0, max_vert_accel_mps2=5.0, dt_s=0.01)


def _step_map() -> TerrainMap:
    m = TerrainMap()
    for i in range(0, 1000):
        m.add_hit(i * 0.1, 5.0 if i >= 125 else 0.0)
    return m


def test_first_move_is_limited_by_the_b2_slew_and_targets_d_2_5m_ahead():
    p = PLANNERS.create("mpc_path", ctx=CTX)
    m = _step_map()
    plan = p.plan(0.0, VehicleState(t=0.0, x=10.0, alt=40.0, vx=10.0, vz_up=0.0), m)
    # D(12.5 m) = 45: it wants to climb hard; the first acceleration is limited to 0 + 3
    assert plan.alt_ref == pytest.approx(40.0 + 0.5 * 3.0 * 0.01**2, abs=1e-9)
    assert plan.climb_ref == pytest.approx(3.0 * 0.01, abs=1e-9)
    assert plan.s.size == 51 and plan.s[-1] == pytest.approx(15.0)


def test_reference_converges_to_d_with_bounded_acceleration():
    p = PLANNERS.create("mpc_path", ctx=CTX)
    m = _step_map()
    refs, alt, vz = [], 40.0, 0.0
    for k in range(600):
        t = k * 0.01
        # a vehicle that tracks the reference perfectly: the plan continues its own profile
        plan = p.plan(t, VehicleState(t=t, x=10.0, alt=alt, vx=0.0, vz_up=vz), m)
        refs.append(plan.alt_ref)
        alt, vz = plan.alt_ref, plan.climb_ref
    assert p.anchor.reanchored == 0
    refs = np.array(refs)
    assert refs[-1] == pytest.approx(45.0, abs=0.05)
    acc = np.diff(refs, 2) / 0.01**2
    assert acc.max() <= 5.0 + 1e-6 and acc.min() >= -5.0 - 1e-6

"""Exact first-hit ray casting against terrain polylines, vertical faces and occlusion included."""

import math

import numpy as np
import pytest

import sitl.terrain.polyline as polyline
from sitl.terrain import Terrain, make_terrain


def unit_towards(ox, oa, px, pa):
    d = math.hypot(px - ox, pa - oa)
    return (px - ox) / d, (pa - oa) / d, d


def test_flat_45_deg_from_40_m_is_40_sqrt2():
    t = make_terrain("flat")
    a = math.radians(45.0)
    d = t.raycast(10.0, 40.0, math.sin(a), -math.cos(a), 70.0)
    assert d == pytest.approx(40.0 * math.sqrt(2.0), rel=1e-12)
    assert round(d, 3) == 56.569


def test_beam_hits_the_step_face():
    t = make_terrain("step")
    dx, du, dist = unit_towards(20.0, 45.0, 50.0, 2.5)  # face at x = 50 spans 0..5 m
    assert t.raycast(20.0, 45.0, dx, du, 70.0) == pytest.approx(dist, rel=1e-12)
    assert dist == pytest.approx(math.hypot(30.0, 42.5))
    dx, du, dist = unit_towards(20.0, 45.0, 49.0, 0.0)  # steeper: the ground before the face
    assert t.raycast(20.0, 45.0, dx, du, 70.0) == pytest.approx(dist, rel=1e-12)


def test_horizontal_beams_hit_faces_from_either_side():
    t = make_terrain("step")
    assert t.raycast(20.0, 2.5, 1.0, 0.0, 70.0) == pytest.approx(30.0)
    assert t.raycast(100.0, 2.5, -1.0, 0.0, 70.0) == pytest.approx(20.0)  # down face at 80
    assert t.raycast(45.0, 5.0, 1.0, 0.0, 70.0) == pytest.approx(5.0)  # the face's top corner
    assert t.raycast(55.0, 5.0, 1.0, 0.0, 70.0) == 0.0  # starts on the top, collinear with it


def test_double_step_beam_past_the_edge_hits_the_lower_ground():
    t = make_terrain("double_step")
    dx, du, dist = unit_towards(40.0, 45.0, 52.0, 0.0)  # clears (50, 5): at x = 50 the beam is at 7.5 m
    assert t.raycast(40.0, 45.0, dx, du, 70.0) == pytest.approx(dist, rel=1e-12)


def test_double_step_occlusion_first_hit_only():
    t = make_terrain("double_step")
    dx, du, _ = unit_towards(20.0, 45.0, 52.0, 0.0)  # aimed into the gap, but the first step is in the way
    d = t.raycast(20.0, 45.0, dx, du, 70.0)
    assert d == pytest.approx(40.0 / 45.0 * math.hypot(32.0, 45.0), rel=1e-12)  # top of step 1 at alt 5
    assert 20.0 + d * dx == pytest.approx(20.0 + 32.0 * 40.0 / 45.0)


def test_beam_grazing_the_top_corner_is_blocked():
    t = make_terrain("double_step")
    dx, du, dist = unit_towards(40.0, 45.0, 50.0, 5.0)  # exactly through the corner (50, 5)
    assert t.raycast(40.0, 45.0, dx, du, 70.0) == pytest.approx(dist, rel=1e-12)


def test_vertices():
    t = make_terrain("trapezoid")
    for px, pa in [(57.5, 5.0), (72.5, 5.0), (50.0, 0.0), (80.0, 0.0)]:
        dx, du, dist = unit_towards(30.0, 45.0, px, pa)
        if px == 80.0:  # (80, 0) is hidden behind the plateau from there
            assert t.raycast(30.0, 45.0, dx, du, 70.0) < dist
            continue
        assert t.raycast(30.0, 45.0, dx, du, 70.0) == pytest.approx(dist, rel=1e-12)
    s = make_terrain("step")
    dx, du, dist = unit_towards(20.0, 45.0, 50.0, 0.0)  # the foot of the face
    assert s.raycast(20.0, 45.0, dx, du, 70.0) == pytest.approx(dist, rel=1e-12)


def test_vertical_beams_at_faces_see_the_higher_side():
    t = make_terrain("step")
    assert t.raycast(50.0, 40.0, 0.0, -1.0, 70.0) == pytest.approx(35.0)
    assert t.raycast(80.0, 40.0, 0.0, -1.0, 70.0) == pytest.approx(35.0)
    assert t.raycast(80.05, 40.0, 0.0, -1.0, 70.0) == pytest.approx(40.0)


def test_no_hit_cases():
    t = make_terrain("step")
    assert t.raycast(20.0, 45.0, 1.0, 0.0, 70.0) is None  # horizontal above everything
    assert t.raycast(20.0, 45.0, 0.0, 1.0, 70.0) is None  # upward
    assert t.raycast(20.0, 45.0, 0.0, -1.0, 40.0) is None  # too short
    assert t.raycast(20.0, 45.0, 0.0, -1.0, 45.0) == pytest.approx(45.0)  # max range inclusive
    assert t.raycast(20.0, 45.0, 0.0, -1.0, 0.0) is None
    assert t.raycast(-50.0, 10.0, -0.6, -0.8, 70.0) == pytest.approx(12.5)  # flat before the first vertex


def _reference(t, ox, oa, dx, du, rng_m):
    """First hit by dense marching + bisection on alt - h(x) (faces via the higher side)."""
    ts = np.linspace(0.0, rng_m, 70001)
    gap = oa + ts * du - t.heights(ox + ts * dx)
    below = np.flatnonzero(gap <= 0.0)
    return None if len(below) == 0 else ts[below[0]]


@pytest.mark.parametrize("name", ["sine", "step_sine", "random", "double_step", "step"])
def test_matches_dense_reference_and_numpy_matches_loop(name, monkeypatch):
    t = make_terrain(name, seed=5)
    rng = np.random.default_rng(11)
    for _ in range(25):
        ox, oa = rng.uniform(0.0, 300.0), rng.uniform(8.0, 50.0)
        a = rng.uniform(-0.3, 1.3)
        dx, du = math.sin(a), -math.cos(a)
        d = t.raycast(ox, oa, dx, du, 70.0)
        ref = _reference(t, ox, oa, dx, du, 70.0)
        if ref is None:
            assert d is None
        else:
            assert d == pytest.approx(ref, abs=70.0 / 70000 + 1e-9)
        monkeypatch.setattr(polyline, "_NUMPY_MIN_SEGMENTS", 0)
        dn = t.raycast(ox, oa, dx, du, 70.0)
        monkeypatch.setattr(polyline, "_NUMPY_MIN_SEGMENTS", 10**9)
        dl = t.raycast(ox, oa, dx, du, 70.0)
        monkeypatch.undo()
        assert (dn is None and dl is None) or dn == pytest.approx(dl, rel=1e-12, abs=1e-12)


def test_numpy_path_handles_faces_and_collinear(monkeypatch):
    monkeypatch.setattr(polyline, "_NUMPY_MIN_SEGMENTS", 0)
    t = make_terrain("step")
    assert t.raycast(20.0, 2.5, 1.0, 0.0, 70.0) == pytest.approx(30.0)
    assert t.raycast(55.0, 5.0, 1.0, 0.0, 70.0) == 0.0
    assert t.raycast(50.0, 40.0, 0.0, -1.0, 70.0) == pytest.approx(35.0)
    assert t.raycast(20.0, 45.0, 1.0, 0.0, 70.0) is None


def test_direction_must_be_a_unit_vector():
    with pytest.raises(ValueError, match="not a unit vector"):
        make_terrain("flat").raycast(0.0, 10.0, 0.0, 0.0, 70.0)


def test_custom_polyline_validation():
    with pytest.raises(ValueError, match="decreases"):
        Terrain([0.0, 2.0, 1.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="at least 2"):
        Terrain([0.0], [0.0])

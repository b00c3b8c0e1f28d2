"""Terrain map built from exact beams: thesis step and double step, pitch independence, bounded memory."""

import math

import numpy as np
import pytest

from companion.filter import FilterConfig, TerrainEstimator
from companion.messages import Attitude, Position, RangeSample
from companion.terrain import TerrainMap

A45 = math.radians(45)
BEAM45 = (math.sin(A45), 0.0, math.cos(A45))
STEP = ([-100.0, 50.0, 50.0, 80.0, 80.0, 400.0], [0.0, 0.0, 5.0, 5.0, 0.0, 0.0])  # thesis step: 5 m, 50-80 m
DOUBLE_STEP = (
    [-100.0, 42.0, 42.0, 50.0, 50.0, 55.0, 55.0, 65.0, 65.0, 400.0],
    [0.0, 0.0, 5.0, 5.0, 0.0, 0.0, 5.0, 5.0, 0.0, 0.0],
)


def raycast(poly, ox, oalt, dx, dup, max_range=200.0):
    """Distance along unit (dx, dup) from (ox, oalt) to the first polyline crossing (None if none)."""
    xs, hs = poly
    best = None
    for x0, h0, x1, h1 in zip(xs[:-1], hs[:-1], xs[1:], hs[1:], strict=True):
        ex, eh = x1 - x0, h1 - h0
        den = dx * (-eh) - dup * (-ex)
        if abs(den) < 1e-15:
            continue
        rx, rh = x0 - ox, h0 - oalt
        t = (rx * (-eh) - rh * (-ex)) / den
        u = (dx * rh - dup * rx) / den
        if t > 1e-12 and -1e-12 <= u <= 1 + 1e-12 and t <= max_range and (best is None or t < best):
            best = t
    return best


def fly(
    poly,
    pitch_deg=0.0,
    x0=0.0,
    x1=60.0,
    dx=0.1,
    alt=40.0,
    kind="none",
    beam=BEAM45,
    cell=0.1,
    told_pitch=None,
):
    """Fly level at ``alt`` over ``poly`` with exact ranges; ``told_pitch``: the pitch the estimator sees."""
    terrain = TerrainMap(cell_m=cell)
    est = TerrainEstimator(FilterConfig(kind=kind, stuck_s=0.0), terrain)
    a = Attitude(t=0.0, roll=0.0, pitch=math.radians(pitch_deg), yaw=0.0)
    th = math.atan2(beam[0], beam[2]) + a.pitch
    n = int(round((x1 - x0) / dx))
    for i in range(n + 1):
        x, t = x0 + i * dx, i * 0.01
        rng = raycast(poly, x, alt, math.sin(th), -math.cos(th))
        smp = RangeSample(t=t, distance_m=rng, min_m=0.2, max_m=200.0, beam_body=beam)
        told = a.pitch if told_pitch is None else math.radians(told_pitch)
        att = Attitude(t=t, roll=0.0, pitch=told, yaw=0.0)
        est.on_range(smp, att, Position(t=t, x=x, y=0.0, z=-alt, vx=10.0, vy=0.0, vz=0.0))
    return terrain, est


def cells(terrain, s0, s1):
    return terrain.window(s0, s1)


def first_above(w, level):
    return float(w.s[np.argmax(np.where(w.known, w.h, -np.inf) > level)])


@pytest.mark.parametrize("kind", ["none", "median", "lowpass"])
def test_thesis_step_edges_within_one_cell(kind):
    terrain, est = fly(STEP, kind=kind)
    w = cells(terrain, 40.0, 100.0)
    tol = 0.15 if kind == "lowpass" else 1e-9  # the low-pass lags a few samples at the top corner
    ground = (w.s >= 40.0 - 1e-9) & (w.s <= 49.9 + 1e-9)
    top = (w.s >= 50.2 - 1e-9) & (w.s <= 80.0 + 1e-9)
    assert w.known[ground].all() and np.allclose(w.h[ground], 0.0, atol=1e-9)
    assert w.known[top].all() and np.allclose(w.h[top], 5.0, atol=tol)
    assert abs(first_above(w, 2.5) - 50.0) <= 0.1 + 1e-9  # leading edge within one cell
    # behind the trailing edge the 45 deg beam cannot see 80..85 m: left unknown, not interpolated
    shadow = (w.s >= 80.2 - 1e-9) & (w.s <= 84.9 + 1e-9)
    assert not w.known[shadow].any()
    behind = (w.s >= 85.2 - 1e-9) & (w.s <= 100.0 + 1e-9)
    assert w.known[behind].all() and np.allclose(w.h[behind], 0.0, atol=1e-9)
    assert est.counters["glitch_rebased"] == 2  # the first hits (empty map) and the ground past the crest
    assert est.counters["gated"] == 0 and est.counters["glitch_dropped"] == 0


def test_double_step_leaves_the_occluded_gap_unknown():
    terrain, _ = fly(DOUBLE_STEP)
    w = cells(terrain, 40.0, 100.0)
    gap = (w.s >= 50.2 - 1e-9) & (w.s <= 54.8 + 1e-9)
    assert not w.known[gap].any()
    first_top = (w.s >= 42.2 - 1e-9) & (w.s <= 50.0 + 1e-9)
    second_top = (w.s >= 55.2 - 1e-9) & (w.s <= 65.0 + 1e-9)
    assert np.allclose(w.h[first_top], 5.0) and np.allclose(w.h[second_top], 5.0)
    assert abs(first_above(w, 2.5) - 42.0) <= 0.1 + 1e-9
    w2 = cells(terrain, 52.0, 100.0)
    assert abs(first_above(w2, 2.5) - 55.0) <= 0.1 + 1e-9


def test_pitched_pass_builds_the_same_map():
    level, _ = fly(STEP, pitch_deg=0.0)
    pitched, _ = fly(STEP, pitch_deg=-10.0)  # nose down: looks 40 tan(35) = 28 m ahead
    a, b = cells(level, 40.0, 88.0), cells(pitched, 40.0, 88.0)
    both = a.known & b.known
    assert both.sum() > 350
    faces = (np.abs(a.s - 50.0) < 0.05) | (np.abs(a.s - 80.0) < 0.05)  # the cells holding a vertical face
    np.testing.assert_allclose(a.h[both & ~faces], b.h[both & ~faces], atol=1e-9)
    assert abs(first_above(a, 2.5) - first_above(b, 2.5)) <= 0.1 + 1e-9
    # the shadows differ (35 deg sees 80 + 5 tan 35 = 83.5 m on), both stay unknown inside 80.2..83.4
    shadow = (a.s >= 80.2 - 1e-9) & (a.s <= 83.4 + 1e-9)
    assert not a.known[shadow].any() and not b.known[shadow].any()


def test_uncompensated_pitch_would_misplace_the_step():
    """The thesis formula (no attitude) puts the pitched pass's step edge metres away: why we compensate."""
    wrong, _ = fly(STEP, pitch_deg=-10.0, told_pitch=0.0)
    w = cells(wrong, 30.0, 45.0)
    # flat ground seen through a 35 deg beam but read as 45 deg: h = 40 - (40 / cos 35) cos 45
    expected = 40.0 - 40.0 / math.cos(math.radians(35)) * math.cos(A45)
    assert expected == pytest.approx(5.47, abs=0.01)
    assert np.allclose(w.h[w.known], expected, atol=1e-9) and w.known.sum() > 100


def test_map_memory_is_bounded_over_10_km():
    m = TerrainMap(cell_m=0.1, ahead_m=120.0, behind_m=60.0)
    nbytes0 = m.nbytes
    for i in range(10_000):
        x = float(i)
        m.follow(x)
        m.add_segment(x + 39.0, math.sin(0.01 * (x + 39)), x + 40.0, math.sin(0.01 * (x + 40)))
    assert m.nbytes == nbytes0
    assert m.height_at(9999.0 + 40.0) == pytest.approx(math.sin(0.01 * 10039.0))
    assert m.height_at(9999.0 - 59.0) is not None  # within behind_m: kept
    assert m.height_at(9999.0 - 61.0) is None  # behind: dropped
    assert m.height_at(500.0) is None
    assert m.count_at(500.0) == 0
    assert not m.add_hit(100.0, 0.0)  # writing far behind is refused and counted
    assert m.rejected_out_of_window == 1


def test_add_segment_chaining_counts_each_cell_once():
    m = TerrainMap()
    m.add_hit(10.0, 1.0)
    m.add_segment(10.0, 1.0, 10.3, 1.3, include_start=False)
    m.add_segment(10.3, 1.3, 10.5, 1.5, include_start=False)
    assert [m.count_at(10.0 + 0.1 * k) for k in range(6)] == [1, 1, 1, 1, 1, 1]
    assert [m.height_at(10.0 + 0.1 * k) for k in range(6)] == pytest.approx([1.0, 1.1, 1.2, 1.3, 1.4, 1.5])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noisy_beams_with_spikes_thesis_noise(seed):
    """Thesis noise (uniform +-0.5 m on the range) plus 2 % outliers of up to +-20 m, median filter."""
    rng = np.random.default_rng(seed)
    terrain = TerrainMap()
    est = TerrainEstimator(FilterConfig(kind="median"), terrain)
    spikes = 0
    for i in range(601):
        x, t = 0.1 * i, 0.01 * i
        r = raycast(STEP, x, 40.0, math.sin(A45), -math.cos(A45)) + rng.uniform(-0.5, 0.5)
        if rng.random() < 0.02:
            r += 20.0 * (2.0 * rng.random() - 1.0)
            spikes += 1
        smp = RangeSample(t=t, distance_m=r, min_m=0.2, max_m=70.0, beam_body=BEAM45)
        est.on_range(smp, Attitude(t, 0.0, 0.0, 0.0), Position(t, x, 0.0, -40.0, 10.0, 0.0, 0.0))
    w = terrain.window(40.0, 100.0)
    ground = w.known & (w.s < 49.5)
    top = w.known & (w.s > 50.5) & (w.s < 79.5)
    behind = w.known & (w.s > 86.0)
    noise_h = 0.5 * math.cos(A45)  # the range noise seen in the height: 0.354 m
    assert ground.sum() > 80 and top.sum() > 260 and behind.sum() > 120
    for sel, level in ((ground, 0.0), (top, 5.0), (behind, 0.0)):
        assert np.max(np.abs(w.h[sel] - level)) < noise_h
        assert np.sqrt(np.mean((w.h[sel] - level) ** 2)) < 0.15
    assert np.nanmax(w.upper) < 5.0 + noise_h  # no outlier reached the map
    assert not w.known[(w.s > 80.5) & (w.s < 84.5)].any()  # the shadow stays unknown
    assert est.counters["glitch_dropped"] + est.counters["gated"] <= spikes + 2
    assert est.health.healthy


class _ReferenceMap:
    """The map's rules, cell by cell in a dict: what TerrainMap must agree with."""

    def __init__(self, cell=0.1, ahead=12.0, behind=6.0):
        self.cell, self.n = cell, int(math.ceil((ahead + behind) / cell)) + 1
        self.behind, self.origin, self.cells = behind, 0, {}

    def idx(self, s):
        return int(math.floor(s / self.cell + 0.5))

    def follow(self, x):
        self.origin = max(self.origin, self.idx(x - self.behind))

    def add_hit(self, s, h, var):
        i = self.idx(s)
        if not self.origin <= i < self.origin + self.n:
            return False
        self.cells.setdefault(i, []).append((h, var))
        return True

    def cell_stats(self, i):
        """(mean, variance, highest) of cell i, or None when unknown."""
        if not self.origin <= i < self.origin + self.n or i not in self.cells:
            return None
        hs = np.array([h for h, _ in self.cells[i]])
        vs = np.array([v for _, v in self.cells[i]])
        sample_var = hs.var(ddof=1) if hs.size > 1 else 0.0
        return hs.mean(), sample_var + vs.mean(), hs.max()


@pytest.mark.parametrize("seed", [0, 1])
def test_map_agrees_with_a_cell_by_cell_reference_while_sliding(seed):
    """Random hits and window reads over ~400 m with an 18 m map: the storage slides ~20 times."""
    rng = np.random.default_rng(seed)
    m, ref = TerrainMap(cell_m=0.1, ahead_m=12.0, behind_m=6.0), _ReferenceMap()
    x = 0.0
    for _ in range(1200):
        x += rng.uniform(0.0, 0.3) if rng.random() > 0.01 else rng.uniform(10.0, 40.0)  # some jumps
        m.follow(x)
        ref.follow(x)
        for _ in range(int(rng.integers(0, 4))):
            s, h, v = x + rng.uniform(-8.0, 14.0), rng.normal(3.0, 2.0), rng.uniform(0.0, 0.2)
            assert m.add_hit(s, h, v) == ref.add_hit(s, h, v)
        i0 = m.cell_of(x) + int(rng.integers(-70, 40))
        i1 = i0 + int(rng.integers(0, 250))
        w = m.window_cells(i0, i1)
        stats = [ref.cell_stats(i) for i in range(i0, i1 + 1)]
        known = np.array([st is not None for st in stats])
        np.testing.assert_array_equal(w.known, known)
        np.testing.assert_allclose(w.s, np.arange(i0, i1 + 1) * 0.1)
        if known.any():
            got = np.column_stack([w.h, w.var, w.upper])[known]
            want = np.array([st for st in stats if st is not None])
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
        unknown = ~known
        assert np.isnan(w.h[unknown]).all() and np.isinf(w.var[unknown]).all()
        assert np.isnan(w.upper[unknown]).all()
        s0, s1 = i0 * 0.1, i1 * 0.1
        hi, rng_h = m.highest(s0, s1), m.mean_range(s0, s1)
        if known.any():
            assert hi == pytest.approx(float(np.max(w.upper[known])), abs=1e-12)
            assert rng_h == pytest.approx((float(np.min(w.h[known])), float(np.max(w.h[known]))), abs=1e-12)
        else:
            assert hi is None and rng_h is None
        sq = x + rng.uniform(-8.0, 14.0)
        st = ref.cell_stats(ref.idx(sq))
        assert m.count_at(sq) == (0 if st is None else len(ref.cells[ref.idx(sq)]))
        assert m.height_at(sq) == (None if st is None else pytest.approx(st[0], abs=1e-9))
    assert m._base > 2000  # it slid


def test_window_by_position_equals_window_by_cells():
    m = TerrainMap()
    m.add_segment(5.0, 1.0, 9.0, 3.0)
    a, b = m.window(4.96, 9.34), m.window_cells(50, 93)
    for f in ("s", "h", "var", "upper", "known"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert a.known.sum() == 41 and a.h[a.known][-1] == pytest.approx(3.0)
    assert m.highest(0.0, 7.0) == pytest.approx(2.0) and m.highest(0.0, 4.9) is None
    assert m.mean_range(6.0, 8.0) == pytest.approx((1.5, 2.5))
    mean, upper, count = m.raw_cells(50, 93)
    np.testing.assert_array_equal(count > 0, b.known)
    np.testing.assert_array_equal(mean, b.h)  # nan where unknown
    np.testing.assert_array_equal(upper[b.known], b.upper[b.known])
    assert np.all(upper[~b.known] == -np.inf)
    assert m.raw_cells(-5, 10) is None  # reaches outside the map's window
    np.testing.assert_array_equal(m.heights_cells(50, 93), b.h)
    np.testing.assert_array_equal(m.heights_cells(-5, 10), m.window_cells(-5, 10).h)


def test_free_space_bound_is_the_lowest_beam_and_survives_a_slide():
    m = TerrainMap(cell_m=0.1, ahead_m=20.0, behind_m=5.0)
    assert m.add_free(0.0, 10.0, 10.0, 0.0) == 101  # cells 0..100
    m.add_free(0.0, 4.0, 10.0, 4.0)  # a lower, level beam: bounds at 4 m where it is below the first
    w = m.window(0.0, 10.0)
    first = 10.0 - np.clip(w.s + 0.05, 0.0, 10.0)  # the sloped beam at each cell's far edge
    np.testing.assert_allclose(w.free, np.minimum(first, 4.0), atol=1e-12)
    assert not w.known.any() and np.isinf(m.window(10.2, 12.0).free).all()
    m2 = TerrainMap(cell_m=0.1, ahead_m=20.0, behind_m=5.0)
    m2.follow(20.0)  # window 15..40 m
    assert m2.add_free(15.0, 20.0, 40.0, 0.0) == 251
    before = m2.window(26.0, 40.0).free.copy()
    m2.follow(30.3)  # origin 25.3 m: past the end of the storage, the live cells move to its front
    np.testing.assert_allclose(m2.window(26.0, 40.0).free, before, atol=1e-12)
    assert np.isinf(m2.window(40.1, 50.0).free).all()

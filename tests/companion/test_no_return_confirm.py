"""A no-return proves free air only when no-returns persist (``[filter] no_return_confirm_s``, issue 21).

A rangefinder that loses samples at random reports them as no return amid its returns; each one taken for
free air down to the lowest known ground bounded rising ground (a hollow's side, a face) metres below the
truth, and the ``envelope`` planner flew into it (the random sweep's last three contacts). The property
below: seeded random grounds (a face or a ramp ahead, 3-25 m high), vehicle heights, speeds, pitches,
sensor rates and dropout rates; every free-space bound the estimator writes must be at or above the true
ground. With the bound written at once (``no_return_confirm_s = 0``, the old behaviour) the same family
breaks it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.filter import FilterConfig, TerrainEstimator
from companion.messages import Attitude, Position, RangeSample
from companion.terrain import TerrainMap
from companion.terrain.geometry import beam_world

TILTED = (math.sin(math.radians(45.0)), 0.0, math.cos(math.radians(45.0)))  # 45 deg forward, body frame
LEVEL = Attitude(t=0.0, roll=0.0, pitch=0.0, yaw=0.0)


def _ground(rng):
    """A random profile: level at 0, then a face (or a ramp) from s_w rising by H, level on top."""
    s_w = rng.uniform(3.0, 30.0)
    height = rng.uniform(3.0, 25.0)
    run = 0.0 if rng.random() < 0.5 else rng.uniform(2.0, 20.0)
    return lambda s: np.clip((s - s_w) / max(run, 1e-3), 0.0, 1.0) * height


def _cast(ground, x, alt, n, d, max_m=70.0):
    r = np.arange(0.2, max_m, 0.01)
    below = alt - r * d <= ground(x + r * n)
    return float(r[np.argmax(below)]) if below.any() else None


def _fly(seed: int, confirm_s: float) -> tuple[float, int]:
    """The worst (true ground - free bound) over the map after 3 s, and the no-returns seen."""
    rng = np.random.default_rng(seed)
    ground = _ground(rng)
    alt, v = rng.uniform(3.0, 12.0), rng.uniform(0.0, 6.0)
    rate = float(rng.choice([10.0, 20.0, 50.0, 100.0]))
    p_drop = rng.uniform(0.05, 0.3)
    pitch0, pitch_amp = rng.uniform(-0.3, 0.3), rng.uniform(0.0, 0.5)  # rad; + nose down here
    m = TerrainMap()
    est = TerrainEstimator(FilterConfig(kind="none", no_return_confirm_s=confirm_s), m)
    lost = 0
    for k in range(int(3.0 * rate)):
        t = 1.0 + k / rate
        x = v * (t - 1.0)
        att = Attitude(t=t, roll=0.0, pitch=-(pitch0 + pitch_amp * math.sin(2.0 * t)), yaw=0.0)
        n, _, d = beam_world(att, TILTED)
        r = _cast(ground, x, alt, n, d) if d > 0.05 else None
        if r is not None and rng.random() < p_drop:
            r, lost = None, lost + 1
        if r is not None:
            r += rng.uniform(-0.05, 0.05)
        est.on_range(RangeSample(t, r, 0.2, 70.0, TILTED), att, Position(t, x, 0.0, -alt, v, 0.0, 0.0))
    w = m.window(-5.0, 80.0)
    ok = np.isfinite(w.free)
    # the bound is taken at a cell's far edge: compare with the true ground over the cell (0.1 m)
    true = np.maximum(ground(w.s - 0.05), ground(w.s + 0.05))
    return (float((true - w.free)[ok].max()) if ok.any() else -math.inf), lost


SEEDS = range(40)


def test_a_lost_sample_among_returns_bounds_no_ground_below_the_truth():
    worst = [_fly(seed, 0.5) for seed in SEEDS]
    assert sum(lost for _, lost in worst) > 200  # the family does lose samples among its returns
    assert max(w for w, _ in worst) <= 0.1  # noise 0.05 m: no bound under the ground


def test_written_at_once_the_same_family_bounds_ground_below_the_truth():
    """The old behaviour on the same family: lost samples bound the face metres under the truth."""
    bad = [w for w, _ in (_fly(seed, 0.0) for seed in SEEDS) if w > 1.0]
    assert len(bad) >= 5 and max(bad) > 3.0


def _stream(est, samples, alt=30.0):
    for t, r in samples:
        est.on_range(RangeSample(t, r, 0.2, 70.0, TILTED), LEVEL, Position(t, 0.0, 0.0, -alt, 0.0, 0.0, 0.0))


def test_a_streak_of_no_returns_writes_its_free_air_once_confirmed():
    """Over ground 0 seen from 30 m, then only no-returns: nothing beyond the hits' beams for 0.5 s, then the
    whole streak's free air (clipped at the lowest known ground, 0 m: 30 m ahead); a return in between
    drops the streak."""
    m = TerrainMap()
    est = TerrainEstimator(FilterConfig(kind="none"), m)
    _stream(est, [(1.0 + 0.01 * k, 30.0 * math.sqrt(2.0)) for k in range(4)])
    bounded0 = int(np.isfinite(m.window(0.0, 60.0).free).sum())
    # 0.4 s of no-returns, a return, 0.4 s more: never 0.5 s in a row -- nothing more written
    _stream(est, [(1.1 + 0.01 * k, None) for k in range(40)] + [(1.5, 30.0 * math.sqrt(2.0))])
    _stream(est, [(1.51 + 0.01 * k, None) for k in range(40)])
    assert est.counters["no_return_unconfirmed"] == 40 and est.counters["no_return_confirmed"] == 0
    assert int(np.isfinite(m.window(0.0, 60.0).free).sum()) == bounded0
    # 0.11 s more of the same streak: over 0.5 s, 52 samples, all of them written now
    _stream(est, [(1.91 + 0.01 * k, None) for k in range(12)])
    assert est.counters["no_return_confirmed"] == 52
    w = m.window(0.0, 60.0)
    assert np.isfinite(w.free[w.s < 28.5]).all() and not np.isfinite(w.free[w.s > 30.5]).any()


@pytest.mark.parametrize("bad", [-0.1, float("nan")])
def test_a_negative_confirm_time_is_refused(bad):
    with pytest.raises(ValueError, match="no_return_confirm_s"):
        FilterConfig(no_return_confirm_s=bad)

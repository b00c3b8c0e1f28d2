"""``TerrainMap.add_free``'s in-place arithmetic gives the bits of the formula it replaced."""

from __future__ import annotations

import random

import numpy as np

from companion.terrain.map import TerrainMap


def _reference(m: TerrainMap, free: np.ndarray, s0, z0, s1, z1) -> int:
    """The formula as it was written before: np.clip, then z0 + slope * (edge - s0)."""
    if not s1 > s0:
        return 0
    cell = m.cell_m
    lo, hi = max(m.cell_of(s0), m._origin), min(m.cell_of(s1), m._origin + m._n - 1)
    if hi < lo:
        return 0
    idx = np.arange(lo, hi + 1)
    slope = (z1 - z0) / (s1 - s0)
    edge = np.clip(idx * cell + (0.5 * cell if slope < 0 else -0.5 * cell), s0, s1)
    z = z0 + slope * (edge - s0)
    a, b = lo - m._base, hi + 1 - m._base
    np.minimum(free[a:b], z, out=free[a:b])
    return b - a


def test_add_free_equals_the_clip_formula_bit_for_bit_on_random_beams():
    rng = random.Random(7)
    bounded = 0
    for _ in range(400):
        cell = rng.choice((0.1, 0.25, 0.5))
        m = TerrainMap(cell, rng.uniform(20, 120), rng.uniform(0, 60))
        x = rng.uniform(-50, 200)
        m.follow(x)
        ref = m._free.copy()
        for _ in range(8):
            s0 = x + rng.uniform(-70, 150)
            s1 = s0 + rng.choice((0.0, rng.uniform(-1, 0.3), rng.uniform(0, 80), rng.uniform(0, 0.2)))
            z0, z1 = rng.uniform(-10, 60), rng.uniform(-10, 60)
            n = m.add_free(s0, z0, s1, z1)
            assert n == _reference(m, ref, s0, z0, s1, z1)
            bounded += n
        assert m._free.tobytes() == ref.tobytes()
    assert bounded > 50_000  # the beams crossed the window, not only missed it

"""Optional seeded wind: a constant mean plus first-order Gauss-Markov gusts, acting through linear drag."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class WindConfig:
    mean_x_mps: float = 0.0  # m/s, north
    mean_y_mps: float = 0.0  # m/s, east
    mean_up_mps: float = 0.0  # m/s, up
    gust_sigma_mps: float = 0.0  # m/s, stationary standard deviation of each gust component
    gust_tau_s: float = 2.0  # s, gust correlation time
    seed: int = 0

    @property
    def enabled(self) -> bool:
        return bool(self.mean_x_mps or self.mean_y_mps or self.mean_up_mps or self.gust_sigma_mps)


class Wind:
    """Wind velocity (north, east, up) [m/s]; advanced once per physics step, held within the step.

    It only acts through the preset's ``linear_drag_n_per_mps`` (drag force ``-k (v - wind)``), so it has no
    effect on a drag-free preset such as ``thesis``.
    """

    def __init__(self, cfg: WindConfig):
        if cfg.gust_sigma_mps < 0 or cfg.gust_tau_s <= 0:
            raise ValueError("WindConfig: gust_sigma_mps must be >= 0 and gust_tau_s > 0")
        self.cfg = cfg
        self._rng = np.random.default_rng(cfg.seed)
        self._gust = (0.0, 0.0, 0.0)

    @property
    def velocity(self) -> tuple[float, float, float]:
        c, g = self.cfg, self._gust
        return (c.mean_x_mps + g[0], c.mean_y_mps + g[1], c.mean_up_mps + g[2])

    def advance(self, dt: float) -> tuple[float, float, float]:
        c = self.cfg
        if c.gust_sigma_mps > 0:
            a = math.exp(-dt / c.gust_tau_s)
            s = c.gust_sigma_mps * math.sqrt(1.0 - a * a)
            n = self._rng.standard_normal(3)
            self._gust = tuple(a * gi + s * float(ni) for gi, ni in zip(self._gust, n, strict=True))
        return self.velocity

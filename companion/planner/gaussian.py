"""``gaussian``: the thesis Gaussian-filter planner (Sec. 3.4, Appendix B.1 ``PathMode`` case 1).

B.1: ``VL = Zd(i:i+10)`` -- the desired altitude D = h + c* of the 11 cells (0.1 m) from the
vehicle's cell forward; ``gaus = fspecial('gaussian', [1 22], sigma)``; ``g = gaus(1:11)``;
command = ``sum(VL .* g) / sum(g)``. fspecial centres its 22 taps at 11.5, so the 11 taps used
are the *left* half ``exp(-d^2 / (2 sigma^2))``, ``d = 10.5, 9.5, ..., 0.5``: the weight *grows*
toward the far cell. The text (Sec. 3.4) says the left half was chosen to weight the cells
*closer* to the vehicle more; the code does the opposite. We replicate the code.

sigma: B.1 sets ``segma = segma_up (25)``, then ``if alt - EleDes > 3.5: 5 elseif alt - EleDes < 2:
25`` with ``Xp(6,i)`` the *absolute* altitude and ``EleDes`` the desired clearance (40): so 5 when
``alt - c* > 3.5`` and 25 otherwise (the ``< 2`` branch sets the default again, so the band
2..3.5 m keeps 25). Replicated, including the absolute altitude (the thesis flew over h = 0
before its obstacles, where this equals "clearance above desired"). The usual summary "25 climbing,
5 descending" is this rule read generously.

Deviations: B.1 pre-fills unseen cells with ``EleDes`` (i.e. assumes flat ground at h = 0). We
use the nearest known cell behind (else ahead); with no known cell in the 11 we hold the current
altitude. ``climb_ref`` is 0 (the thesis has no feed-forward). The profile (``Plan.s/alt``) is the
single commanded point at the vehicle (B.1 plots ``XX(i) = Xp(4,i)``).
"""

from __future__ import annotations

import numpy as np

from companion.messages import Plan, VehicleState
from companion.planner._common import fill_unknown, heights_ahead
from companion.planner.base import PLANNERS, PlannerContext
from companion.terrain import TerrainMap


def fspecial_gaussian_1d(n: int, sigma: float) -> np.ndarray:
    """Matlab ``fspecial('gaussian', [1 n], sigma)``: taps at ``-(n-1)/2 .. (n-1)/2``, sum 1."""
    d = np.arange(n) - (n - 1) / 2.0
    w = np.exp(-(d * d) / (2.0 * sigma * sigma))
    return w / w.sum()


@PLANNERS.register("gaussian", "thesis Gaussian filter over the 11 cells ahead (B.1 case 1)")
class GaussianPlanner:
    """Thesis Gaussian filter (B.1 case 1)."""

    name = "gaussian"

    def __init__(
        self,
        ctx: PlannerContext | None = None,
        samples: int = 11,
        sigma_up: float = 25.0,
        sigma_down: float = 5.0,
        high_m: float = 3.5,
        low_m: float = 2.0,
    ):
        self.ctx = ctx or PlannerContext()
        if samples < 1:
            raise ValueError(f"gaussian: samples must be >= 1, got {samples}")
        self.samples = samples
        self.sigma_up, self.sigma_down = sigma_up, sigma_down
        self.high_m, self.low_m = high_m, low_m
        self._w = {s: self._weights(s) for s in (sigma_up, sigma_down)}

    def _weights(self, sigma: float) -> np.ndarray:
        g = fspecial_gaussian_1d(2 * self.samples, sigma)[: self.samples]
        return g / g.sum()

    def reset(self) -> None:
        pass

    def sigma(self, alt: float) -> float:
        sigma = self.sigma_up
        if alt - self.ctx.clearance_m > self.high_m:
            sigma = self.sigma_down
        elif alt - self.ctx.clearance_m < self.low_m:
            sigma = self.sigma_up
        return sigma

    def plan(self, t: float, state: VehicleState, terrain: TerrainMap) -> Plan:
        h = heights_ahead(terrain, state.x, self.samples - 1)
        h = fill_unknown(h, h == h)  # nan (unknown) != nan
        if h is None:
            alt_ref = state.alt
        else:
            alt_ref = float(np.dot(h + self.ctx.clearance_m, self._w[self.sigma(state.alt)]))
        return Plan(
            t=t,
            alt_ref=alt_ref,
            climb_ref=0.0,
            speed_ref=self.ctx.speed_mps,
            s=np.array([state.x]),
            alt=np.array([alt_ref]),
            planner=self.name,
        )
